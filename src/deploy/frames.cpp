#include "deploy/frames.hpp"

#include <ATen/ATen.h>

namespace hgf::deploy {

Eigen::Matrix4d mirror(const Eigen::Matrix4d& T) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  M(0, 0) = -1;
  return M * T * M;
}

Eigen::Matrix4d wrist_pose(const HandDetection& d, const hand::HandModel& hand) {
  const auto opts = at::TensorOptions().dtype(at::kDouble);
  hand::HandInput in;
  in.pose = at::zeros({1, 45}, opts);
  in.shape = at::empty({1, 10}, opts);
  for (int k = 0; k < 10; ++k) in.shape[0][k] = d.betas[static_cast<size_t>(k)];
  // J_0(β) of the rest pose: the finger pose does not move the root joint.
  const auto T0 = hand.forward(in).T_out_wrist[0].contiguous();
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = d.global_orient;
  Eigen::Vector3d t = d.cam_t;
  if (!d.right) t.x() = -t.x();
  for (int a = 0; a < 3; ++a) T(a, 3) = T0[a][3].item<double>() + t[a];
  return T;
}

Eigen::Matrix4d grasp_in_camera(const HandDetection& d, const Eigen::Matrix4d& T_cam_wrist,
                                const Eigen::Matrix4d& T_wrist_grasp) {
  const Eigen::Matrix4d T = T_cam_wrist * T_wrist_grasp;
  return d.right ? T : mirror(T);
}

}  // namespace hgf::deploy
