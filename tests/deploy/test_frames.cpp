// Deployment frames against hand-computed cases: a wrist-frame grasp lands where expected in the
// camera and base frames, left hands go through the mirrored camera, mirroring is an involution.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "deploy/frames.hpp"
#include "hand/procedural.hpp"

namespace hgf {
namespace {

Eigen::Vector3d pos(const Eigen::Matrix4d& T) {
  return T.col(3).head(3);
}
Eigen::Vector3d axis(const Eigen::Matrix4d& T, int k) {
  return T.col(k).head(3);
}
Eigen::Matrix3d rot(const Eigen::Matrix4d& T) {
  return T.topLeftCorner(3, 3);
}

TEST(DeployFrames, WristGraspToCameraAndBase) {
  const hand::ProceduralHand hand;
  deploy::HandDetection d;
  d.global_orient = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  d.cam_t = Eigen::Vector3d(0.02, -0.01, 0.5);
  const auto Tcw = deploy::wrist_pose(d, hand);
  // J_0(β = 0) of the procedural hand, read independently from its joint output.
  hand::HandInput in;
  in.pose = at::zeros({1, 45}, at::kDouble);
  in.shape = at::zeros({1, 10}, at::kDouble);
  const auto J = hand.forward(in).joints[0][0];
  const Eigen::Vector3d J0(J[0].item<double>(), J[1].item<double>(), J[2].item<double>());
  // A grasp 10 cm along the wrist x axis, approach along wrist y.
  Eigen::Matrix4d Twg = Eigen::Matrix4d::Identity();
  Twg.block<3, 3>(0, 0) << 0, 1, 0, 0, 0, 1, 1, 0, 0;  // columns: x_G = z_W, y_G = x_W, z_G = y_W
  Twg(0, 3) = 0.1;
  const auto Tcg = deploy::grasp_in_camera(d, Tcw, Twg);
  // By hand: R_z(90°) maps x_W -> y_C, y_W -> -x_C; position = J0 + cam_t + (0, 0.1, 0).
  const Eigen::Vector3d expect_p = J0 + d.cam_t + Eigen::Vector3d(0, 0.1, 0);
  EXPECT_TRUE(pos(Tcg).isApprox(expect_p, 1e-12));
  const Eigen::Vector3d approach = axis(Tcg, 2);
  EXPECT_TRUE(approach.isApprox(Eigen::Vector3d(-1, 0, 0), 1e-12));
  // Robot base 1 m in front of the camera, looking back (rotation of π about y).
  Eigen::Matrix4d Tbc = Eigen::Matrix4d::Identity();
  Tbc.topLeftCorner<3, 3>() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()).toRotationMatrix();
  Tbc(2, 3) = 1.0;
  const Eigen::Matrix4d Tbg = Tbc * Tcg;
  EXPECT_TRUE(
      pos(Tbg).isApprox(Eigen::Vector3d(-expect_p.x(), expect_p.y(), 1.0 - expect_p.z()), 1e-12));
  EXPECT_TRUE(axis(Tbg, 2).isApprox(Eigen::Vector3d(1, 0, 0), 1e-12));
}

TEST(DeployFrames, LeftHandsGoThroughTheMirroredCamera) {
  const hand::ProceduralHand hand;
  deploy::HandDetection d;
  d.global_orient =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  d.cam_t = Eigen::Vector3d(0.05, 0.01, 0.6);
  d.right = false;
  const auto Tmw = deploy::wrist_pose(d, hand);
  d.right = true;
  const auto Trw = deploy::wrist_pose(d, hand);
  // Same hand, mirrored camera: only the x of the translation's cam_t part flips.
  EXPECT_NEAR(Tmw(0, 3) - Trw(0, 3), -2 * 0.05, 1e-12);
  EXPECT_TRUE(rot(Tmw).isApprox(rot(Trw)));
  Eigen::Matrix4d Twg = Eigen::Matrix4d::Identity();
  Twg.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(1.1, Eigen::Vector3d(0, 1, 1).normalized()).toRotationMatrix();
  Twg.topRightCorner<3, 1>() << 0.03, 0.08, -0.01;
  d.right = false;
  const auto Tcg = deploy::grasp_in_camera(d, Tmw, Twg);
  // The grasp's TCP is the mirror image of the right-hand grasp point in the mirrored camera.
  const Eigen::Vector3d p_m = pos(Tmw * Twg);
  EXPECT_TRUE(pos(Tcg).isApprox(Eigen::Vector3d(-p_m.x(), p_m.y(), p_m.z()), 1e-12));
  EXPECT_NEAR(rot(Tcg).determinant(), 1.0, 1e-12);  // still a proper rotation
  EXPECT_TRUE(deploy::mirror(deploy::mirror(Tcg)).isApprox(Tcg, 1e-15));
}

}  // namespace
}  // namespace hgf
