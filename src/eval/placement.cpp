#include "eval/placement.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>

#include <torch/torch.h>

#include "core/error.hpp"
#include "hand/hand_model.hpp"
#include "render/image_io.hpp"

namespace hgf::eval {

const char* wrist_name(Wrist w) {
  return w == Wrist::True ? "true" : "estimated";
}

Wrist parse_wrist(const std::string& name, const std::string& where) {
  if (name == "true") return Wrist::True;
  check(name == "estimated", where,
        "the wrist is '" + name +
            "'; expected 'true' (the labels' wrist) or 'estimated' (the reconstructed wrist, "
            "Z-only ICP with depth, as infer places grasps)");
  return Wrist::Estimated;
}

Eigen::MatrixX3d estimated_hand_vertices(const hand::HandModel& hand_model, const data::Sample& s) {
  Eigen::MatrixX3d V(static_cast<Eigen::Index>(s.hand_vertices.size() / 3), 3);
  if (s.estimate.hand_pose == s.hand_pose && s.estimate.hand_shape == s.hand_shape) {
    for (Eigen::Index v = 0; v < V.rows(); ++v)
      for (int a = 0; a < 3; ++a) V(v, a) = s.hand_vertices[static_cast<size_t>(v * 3 + a)];
    return V;
  }
  const auto f64 = torch::TensorOptions().dtype(torch::kDouble);
  auto pose = s.estimate.hand_pose;
  auto shape = s.estimate.hand_shape;
  const auto out = hand_model.forward({torch::from_blob(pose.data(), {1, 45}, f64).clone(),
                                       torch::from_blob(shape.data(), {1, 10}, f64).clone(),
                                       {},
                                       {}});
  // Into the estimate's wrist frame (the model's output frame may be offset, e.g. MANO's J0).
  const auto T = out.T_out_wrist[0].contiguous();
  const auto X = (out.vertices[0] - T.slice(0, 0, 3).select(1, 3))
                     .matmul(T.slice(0, 0, 3).slice(1, 0, 3))
                     .contiguous();  // R⁻¹ (x - t), row form: (x - t) R
  check(X.size(0) == V.rows(), "eval", "the hand model's vertex count differs from the dataset's");
  const double* x = X.data_ptr<double>();
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    for (int a = 0; a < 3; ++a) V(v, a) = x[v * 3 + a];
  return V;
}

render::Intrinsics crop_camera(const data::Sample& s, int S) {
  render::Intrinsics full;
  full.fx = s.K(0, 0), full.fy = s.K(1, 1), full.cx = s.K(0, 2), full.cy = s.K(1, 2);
  full.width = s.image_size[0], full.height = s.image_size[1];
  return render::crop_intrinsics(full, {s.crop_box[0], s.crop_box[1], s.crop_box[2]}, S);
}

WristPlacement estimated_wrist(const data::Sample& s, int S, const Eigen::MatrixX3d& hand,
                               const Eigen::MatrixX3i& faces, const render::ZIcpOptions& icp,
                               const render::RigidIcpOptions* rigid, render::RigidVertices vertices,
                               const std::vector<bool>* palm) {
  const auto n = static_cast<size_t>(S) * static_cast<size_t>(S);
  check(s.depth.size() == n && s.mask.size() == n,
        "the estimated wrist's registration (eval --wrist estimated, eval-wrist)",
        "sample " + std::to_string(s.index) + " has no " + std::to_string(S) + "x" +
            std::to_string(S) + " depth crop and mask to correct the wrist with");
  WristPlacement p;
  const Eigen::Matrix4d T_W_cam = s.T_cam_wrist.inverse();
  const Eigen::Matrix4d& T_cam_est = s.estimate.T_cam_wrist;
  // The estimated hand in the camera, where the reconstructor put it.
  Eigen::MatrixX3d V(hand.rows(), 3);
  for (Eigen::Index v = 0; v < hand.rows(); ++v)
    V.row(v) = (T_cam_est * hand.row(v).transpose().homogeneous()).head<3>().transpose();
  const Eigen::Vector3d centre = V.colwise().mean().transpose();
  // The detection box: the visible hand's pixels (the rule example frames give infer).
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  for (int v = 0; v < S; ++v)
    for (int u = 0; u < S; ++u)
      if (s.mask[static_cast<size_t>(v) * static_cast<size_t>(S) + static_cast<size_t>(u)] == 1) {
        x0 = std::min<double>(x0, u), y0 = std::min<double>(y0, v);
        x1 = std::max<double>(x1, u + 1), y1 = std::max<double>(y1, v + 1);
      }
  std::vector<Eigen::Vector3d> observed;
  if (x1 > x0) {
    render::DepthImage depth;
    depth.width = depth.height = S;
    depth.metres = s.depth;
    observed = render::observed_points(depth, crop_camera(s, S), {x0, y0, x1, y1}, centre.z(),
                                       icp.max_shift);
  }
  // The same registration infer runs (render::register_hand).
  const auto reg = render::register_hand(V, faces, observed, icp, rigid, vertices, palm);
  p.icp = reg.icp;
  p.rigid = reg.rigid;
  p.palm = reg.palm;
  const Eigen::Matrix4d T_cam_icp = reg.T * T_cam_est;
  p.T_wrist_rgb = T_W_cam * T_cam_est;
  p.T_wrist_depth = T_W_cam * T_cam_icp;
  p.rotation_error =
      Eigen::AngleAxisd(Eigen::Matrix3d(p.T_wrist_rgb.topLeftCorner<3, 3>())).angle();
  p.translation_error = p.T_wrist_rgb.topRightCorner<3, 1>().norm();
  p.translation_error_icp = p.T_wrist_depth.topRightCorner<3, 1>().norm();
  p.rotation_error_icp =
      Eigen::AngleAxisd(Eigen::Matrix3d(p.T_wrist_depth.topLeftCorner<3, 3>())).angle();
  return p;
}

}  // namespace hgf::eval
