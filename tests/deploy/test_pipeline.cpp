// One hand through the deployment path on a rendered synthetic frame: the sample's crop serves as
// the camera image, its ground-truth hand becomes a WiLoR-style detection whose depth is off by
// 6 cm, and the Z-only ICP must bring the wrist back; grasps land at T_cam_wrist · T_wrist_grasp.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cstdio>

#include "core/error.hpp"
#include "data/preview.hpp"
#include "data/shard.hpp"
#include "data/synth.hpp"
#include "deploy/example.hpp"
#include "deploy/pipeline.hpp"
#include "eval/grasp_io.hpp"
#include "hand/procedural.hpp"
#include "render/image_io.hpp"
#include "support/random_model.hpp"
#include "support/scratch.hpp"
#include "support/tiny_data.hpp"

namespace hgf {
namespace {

struct Frame {
  render::Image rgb{1, 1};
  render::DepthImage depth;
  render::Intrinsics K;
  deploy::HandDetection det;
  Eigen::Matrix4d T_cam_wrist;
};

Frame frame_from(const data::Sample& s, int S, const hand::HandModel& hand, double depth_error) {
  Frame f;
  f.rgb = render::Image(S, S);
  f.rgb.rgb = s.rgb;
  f.depth.width = f.depth.height = S;
  f.depth.metres = s.depth;
  const Eigen::Matrix3d K = data::crop_K(s, S);
  f.K.fx = K(0, 0);
  f.K.fy = K(1, 1);
  f.K.cx = K(0, 2);
  f.K.cy = K(1, 2);
  f.K.width = f.K.height = S;
  f.T_cam_wrist = s.T_cam_wrist;
  auto& d = f.det;
  d.global_orient = s.T_cam_wrist.topLeftCorner(3, 3);
  for (size_t k = 0; k < 15; ++k) {
    const Eigen::Vector3d w(s.hand_pose[3 * k], s.hand_pose[3 * k + 1], s.hand_pose[3 * k + 2]);
    d.hand_pose[k] = w.norm() < 1e-15
                         ? Eigen::Matrix3d::Identity()
                         : Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
  }
  for (size_t k = 0; k < 10; ++k) d.betas[k] = s.hand_shape[k];
  d.cam_t.setZero();
  const Eigen::Matrix4d J0 = deploy::wrist_pose(d, hand);  // (R, J_0(β)) with cam_t = 0
  const Eigen::Vector3d p = s.T_cam_wrist.col(3).head(3), j0 = J0.col(3).head(3);
  // WiLoR's depth error moves the hand along the ray through its centre (the weak-perspective
  // projection is kept), which is the direction the Z-only ICP corrects along.
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (size_t v = 0; v < 778; ++v)
    centre += (s.T_cam_wrist * Eigen::Vector4d(s.hand_vertices[3 * v], s.hand_vertices[3 * v + 1],
                                               s.hand_vertices[3 * v + 2], 1.0))
                  .head<3>() /
              778.0;
  d.cam_t = p - j0 + depth_error * centre.normalized();
  double x0 = S, y0 = S, x1 = 0, y1 = 0;
  for (int v = 0; v < S; ++v)
    for (int u = 0; u < S; ++u)
      if (s.mask[static_cast<size_t>(v * S + u)] == 1) {
        x0 = std::min<double>(x0, u), y0 = std::min<double>(y0, v);
        x1 = std::max<double>(x1, u + 1), y1 = std::max<double>(y1, v + 1);
      }
  d.box = {x0, y0, x1, y1};
  return f;
}

model::GraspModel tiny_model() {
  return test::random_tiny_model();
}

TEST(DeployPipeline, IcpFixesTheWristDepthAndGraspsFollow) {
  const auto dir = test::write_rendered_frames(test::scratch_dir("deploy", "pipeline"), 3, 8, 160);
  const data::Dataset ds(dir);
  const hand::ProceduralHand hand;
  auto m = tiny_model();
  deploy::InferOptions o;
  o.sampler.grasps = 6;
  o.sampler.ode.steps = 3;
  for (int64_t i = 0; i < ds.size(); ++i) {
    const auto s = ds.get(i);
    const auto f = frame_from(s, ds.crop_size(), hand, 0.06);
    // Without the error the detection reproduces the ground-truth wrist pose exactly.
    const auto exact = frame_from(s, ds.crop_size(), hand, 0.0);
    EXPECT_LT((deploy::wrist_pose(exact.det, hand) - s.T_cam_wrist).cwiseAbs().maxCoeff(), 1e-9);
    const auto r = deploy::infer_hand(m, hand, f.rgb, &f.depth, f.K, f.det, o);
    ASSERT_EQ(r.icp_status, "applied") << r.icp_status;
    const double before = (r.T_cam_wrist_input.col(3) - s.T_cam_wrist.col(3)).norm();
    const double after = (r.T_cam_wrist.col(3) - s.T_cam_wrist.col(3)).norm();
    EXPECT_NEAR(before, 0.06, 1e-9);
    EXPECT_LT(after, 0.01) << "sample " << i << ": shift " << r.icp.shift;
    ASSERT_EQ(r.T_cam_grasp.size(), 6u);
    for (size_t g = 0; g < 6; ++g)
      EXPECT_LT((r.T_cam_grasp[g] - r.T_cam_wrist * r.T_wrist_grasp[g]).cwiseAbs().maxCoeff(),
                1e-9);
    EXPECT_EQ(r.contact.size(), 778u);
    double sum = 0;
    for (float p : r.class_probs) sum += p;
    EXPECT_NEAR(sum, 1.0, 1e-5);
    // No depth: the ICP is skipped and says so; the WiLoR pose is kept.
    const auto r2 = deploy::infer_hand(m, hand, f.rgb, nullptr, f.K, f.det, o);
    EXPECT_EQ(r2.icp_status, "skipped: no depth");
    EXPECT_TRUE(r2.T_cam_wrist.isApprox(r2.T_cam_wrist_input));
  }
  // Image / intrinsics size mismatch.
  const auto f = frame_from(ds.get(0), ds.crop_size(), hand, 0.0);
  auto K = f.K;
  K.width += 1;
  try {
    deploy::infer_hand(m, hand, f.rgb, &f.depth, K, f.det, o);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(
        std::string(e.what()).find("the RGB image is 160x160 but the intrinsics are for 161x160"),
        std::string::npos)
        << e.what();
  }
}

// The rigid refinement after the Z-only ICP: the detection's wrist turned by 8° about the wrist
// (its origin kept) on rendered frames; with it the wrist comes back (status "applied"; under 4°
// registering every camera-facing vertex, or every one and then the palm's; nearer than the
// turn registering the palm's, fewer points); the palm's stage reports itself and the wrist is
// the stages' product; without the refinement the turn stays (the Z-only ICP moves no rotation)
// and rigid_status is empty. Grasps follow the wrist.
TEST(DeployPipeline, TheRigidRefinementUndoesAWristTurn) {
  const auto dir = test::write_rendered_frames(test::scratch_dir("deploy", "rigid"), 3, 9, 160);
  const data::Dataset ds(dir);
  const hand::ProceduralHand hand;
  auto m = tiny_model();
  deploy::InferOptions o;
  o.sampler.grasps = 4;
  o.sampler.ode.steps = 2;
  const double turn = 8 * 3.14159265358979323846 / 180;
  const Eigen::Matrix3d R_err =
      Eigen::AngleAxisd(turn, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  auto angle = [](const Eigen::Matrix4d& A, const Eigen::Matrix4d& B) {
    return Eigen::AngleAxisd(
               Eigen::Matrix3d(A.topLeftCorner<3, 3>().transpose() * B.topLeftCorner<3, 3>()))
        .angle();
  };
  for (int64_t i = 0; i < ds.size(); ++i) {
    const auto s = ds.get(i);
    auto f = frame_from(s, ds.crop_size(), hand, 0.0);
    f.det.global_orient = R_err * f.det.global_orient;
    f.det.cam_t.setZero();
    f.det.cam_t = s.T_cam_wrist.col(3).head<3>() - deploy::wrist_pose(f.det, hand).col(3).head<3>();
    for (const auto vertices : {render::RigidVertices::Hand, render::RigidVertices::Palm,
                                render::RigidVertices::HandThenPalm}) {
      o.icp_rigid = true;
      o.icp_rigid_vertices = vertices;
      const auto r = deploy::infer_hand(m, hand, f.rgb, &f.depth, f.K, f.det, o);
      EXPECT_NEAR(angle(r.T_cam_wrist_input, s.T_cam_wrist), turn, 1e-9);
      ASSERT_EQ(r.rigid_status, "applied") << "sample " << i << ": " << r.rigid_status;
      const bool palm = vertices == render::RigidVertices::Palm;
      EXPECT_EQ(r.rigid.subset, palm);
      if (vertices == render::RigidVertices::HandThenPalm) {
        // The palm's registration after the hand's (it may find nothing to gain: either status).
        EXPECT_TRUE(r.palm_status == "applied" || r.palm_status.rfind("refused: ", 0) == 0)
            << r.palm_status;
        EXPECT_TRUE(r.palm.model > 0 && r.palm.subset);
        Eigen::Matrix4d shift = Eigen::Matrix4d::Identity();
        shift.topRightCorner<3, 1>() = r.icp.shift * r.icp.ray;
        EXPECT_LT((r.T_cam_wrist - r.palm.T * r.rigid.T * shift * r.T_cam_wrist_input)
                      .cwiseAbs()
                      .maxCoeff(),
                  1e-12);
      } else {
        EXPECT_EQ(r.palm_status, "");
      }
      EXPECT_LT(angle(r.T_cam_wrist, s.T_cam_wrist), (palm ? 1.0 : 0.5) * turn)
          << "sample " << i << ", " << render::rigid_vertices_name(vertices);
      std::printf("sample %lld, %s (%lld points%s): wrist off by %.2f° after the refinement\n",
                  static_cast<long long>(i), render::rigid_vertices_name(vertices),
                  static_cast<long long>(r.rigid.model), r.rigid.subset ? ", the palm's" : "",
                  angle(r.T_cam_wrist, s.T_cam_wrist) * 180 / 3.14159265358979323846);
      for (size_t g = 0; g < r.T_cam_grasp.size(); ++g)
        EXPECT_LT((r.T_cam_grasp[g] - r.T_cam_wrist * r.T_wrist_grasp[g]).cwiseAbs().maxCoeff(),
                  1e-9);
    }
    o.icp_rigid = false;
    const auto z = deploy::infer_hand(m, hand, f.rgb, &f.depth, f.K, f.det, o);
    EXPECT_EQ(z.rigid_status, "");
    EXPECT_NEAR(angle(z.T_cam_wrist, s.T_cam_wrist), turn, 1e-9);
  }
}

// The RGB-D ranking treats the demonstrating hand's depth points as the hand's, not obstacles
// (it is gone when the robot grasps): on rendered frames, whose masks say which pixel is hand
// and which object, the points within RankOptions::hand_clearance of the reconstructed hand are
// the hand's pixels, and infer removes exactly those (brute force over the scene's points).
TEST(DeployPipeline, TheHandsDepthPointsAreNotObstacles) {
  const auto dir =
      test::write_rendered_frames(test::scratch_dir("deploy", "hand_points"), 3, 11, 160);
  const data::Dataset ds(dir);
  const hand::ProceduralHand hand;
  auto m = tiny_model();
  deploy::InferOptions o;
  o.sampler.grasps = 16;
  o.sampler.ode.steps = 2;
  o.icp = false;  // the exact reconstruction: this is about the points, not the ICP's shift
  {  // The random model's grasps within a few cm of the wrist (its translation scale), so that
     // the hand's points land in their grippers: the checks below must see them matter.
    torch::NoGradGuard no_grad;
    m->p_std.fill_(0.03);
  }
  const double clearance = o.rank.hand_clearance;
  ASSERT_GT(clearance, 0);
  for (int64_t i = 0; i < ds.size(); ++i) {
    const auto s = ds.get(i);
    const auto f = frame_from(s, ds.crop_size(), hand, 0.0);
    const auto r = deploy::infer_hand(m, hand, f.rgb, &f.depth, f.K, f.det, o);
    // Brute force: infer's scene (every pixel within scene_radius of the hand's centroid) and
    // each point's distance to the nearest hand vertex; by the mask, which pixels they are.
    const Eigen::Vector3d c = r.vertices_cam.colwise().mean().transpose();
    int64_t scene = 0, near = 0, near_hand = 0, hand_pixels = 0;
    std::vector<Eigen::Vector3d> obstacles;  // the scene less the brute-force hand points
    const int S = ds.crop_size();
    for (int v = 0; v < S; ++v)
      for (int u = 0; u < S; ++u) {
        const size_t k = static_cast<size_t>(v * S + u);
        if (!(f.depth.metres[k] > 0)) continue;
        const Eigen::Vector3d p = f.K.ray(u + 0.5, v + 0.5) * f.depth.metres[k];
        if ((p - c).norm() > o.scene_radius) continue;
        ++scene;
        hand_pixels += s.mask[k] == 1;
        const double d = (r.vertices_cam.rowwise() - p.transpose()).rowwise().norm().minCoeff();
        if (d <= clearance)
          ++near, near_hand += s.mask[k] == 1;
        else
          obstacles.push_back(p);
      }
    EXPECT_EQ(r.scene_points, scene) << "sample " << i;
    EXPECT_EQ(r.hand_points, near) << "sample " << i;
    ASSERT_GT(hand_pixels, 100) << "sample " << i;
    // The removed points are the hand's, and nearly all of the hand is removed; the object
    // loses only what touches the hand.
    EXPECT_GT(static_cast<double>(near_hand) / static_cast<double>(near), 0.9) << "sample " << i;
    EXPECT_GT(static_cast<double>(near_hand) / static_cast<double>(hand_pixels), 0.95)
        << "sample " << i;
    // The widths and collisions are those of the brute-force obstacles.
    std::vector<Eigen::Vector3d> contacts;
    for (Eigen::Index v = 0; v < r.vertices_cam.rows(); ++v)
      if (r.contact[static_cast<size_t>(v)] >= o.rank.contact_threshold)
        contacts.push_back(r.vertices_cam.row(v).transpose());
    const auto expected =
        eval::rank_grasps(r.T_cam_grasp, contacts, obstacles, true, o.gripper, o.rank);
    ASSERT_EQ(r.ranking.scores.size(), expected.scores.size());
    for (size_t g = 0; g < expected.scores.size(); ++g) {
      EXPECT_EQ(r.ranking.scores[g].collision_points, expected.scores[g].collision_points) << g;
      EXPECT_DOUBLE_EQ(r.ranking.scores[g].width, expected.scores[g].width) << g;
    }
    // 0 keeps the hand as an obstacle (a handover): nothing removed, and the hand's points
    // land in the grippers of grasps generated beside it.
    auto keep = o;
    keep.rank.hand_clearance = 0;
    const auto r0 = deploy::infer_hand(m, hand, f.rgb, &f.depth, f.K, f.det, keep);
    EXPECT_EQ(r0.scene_points, scene);
    EXPECT_EQ(r0.hand_points, 0);
    int64_t with_hand = 0, without = 0;
    for (size_t g = 0; g < r0.ranking.scores.size(); ++g) {
      with_hand += r0.ranking.scores[g].collision_points;
      without += r.ranking.scores[g].collision_points;
    }
    EXPECT_GT(with_hand, without) << "sample " << i;
  }
}

// The full-frame example written to disk and read back through the user-facing loaders, as a
// right hand and mirrored as a left hand: the left-hand path (mirrored crop, mirrored camera,
// T -> M T M back) must give the mirror image of the right-hand result, and the ICP must undo
// the 4 cm depth error the example files carry in both.
TEST(DeployPipeline, MirroredFrameGivesMirroredGrasps) {
  const auto dir = test::scratch_dir("deploy", "mirror");
  const data::SynthWorld world(data::SynthOptions{}, 7);
  data::FullFrame frame;
  const auto s = world.generate(16, &frame);
  deploy::write_example(dir + "/right", s, frame, 0.04, false);
  deploy::write_example(dir + "/left", s, frame, 0.04, true);
  const hand::ProceduralHand hand;
  auto m = tiny_model();
  deploy::InferOptions o;
  o.sampler.grasps = 8;
  o.sampler.ode.steps = 3;
  std::vector<deploy::HandResult> res;
  for (const char* side : {"/right", "/left"}) {
    const auto d = dir + side;
    const auto K = deploy::load_intrinsics(d + "/intrinsics.json");
    const auto rgb = render::load_rgb(d + "/rgb.png");
    const auto depth = render::load_depth(d + "/depth.png");
    const auto hands = deploy::load_hands(d + "/hands.json");
    ASSERT_EQ(hands.hands.size(), 1u);
    res.push_back(deploy::infer_hand(m, hand, rgb, &depth, K, hands.hands[0], o));
    ASSERT_EQ(res.back().icp_status, "applied");
    const auto truth = deploy::read_json(d + "/ground_truth.json");
    const auto T_true = pose_from_json(truth["T_cam_wrist"], "truth");
    EXPECT_NEAR((res.back().T_cam_wrist_input.col(3) - T_true.col(3)).norm(), 0.04, 1e-3);
    EXPECT_LT((res.back().T_cam_wrist.col(3) - T_true.col(3)).norm(), 0.01) << side;
  }
  EXPECT_FALSE(res[1].detection.right);
  EXPECT_NEAR(res[0].icp.shift, res[1].icp.shift, 2e-3);
  const Eigen::Matrix4d M = Eigen::Vector4d(-1, 1, 1, 1).asDiagonal();
  ASSERT_EQ(res[0].T_cam_grasp.size(), res[1].T_cam_grasp.size());
  for (size_t k = 0; k < res[0].T_cam_grasp.size(); ++k) {
    const Eigen::Matrix4d mirrored = M * res[0].T_cam_grasp[k] * M;
    EXPECT_LT((mirrored - res[1].T_cam_grasp[k]).cwiseAbs().maxCoeff(), 5e-3) << k;
  }
  EXPECT_LT((M * res[0].T_cam_wrist * M - res[1].T_cam_wrist).cwiseAbs().maxCoeff(), 5e-3);
}

}  // namespace
}  // namespace hgf
