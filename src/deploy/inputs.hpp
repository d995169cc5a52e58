// Inputs of deployment (`hograspflow infer`), parsed and validated with errors that name the
// file, the field and the index:
//   * intrinsics JSON {"fx", "fy", "cx", "cy", "width", "height"} (pixels);
//   * extrinsics JSON {"T_base_cam": 4×4} (camera frame -> robot base frame, metres);
//   * hand reconstructions in WiLoR's output convention (docs/deployment.md, "hands JSON"):
//       {"image_size": [W, H], "focal_length": f,            (both optional)
//        "hands": [{"is_right": true, "box": [x0, y0, x1, y1], "score": 0.9,
//                   "global_orient": 3×3 | 1×3×3 | axis-angle [3],
//                   "hand_pose": 15×3×3 | 15×3 | 45 (axis-angle, MANO joint order),
//                   "betas": [10], "cam_t": [tx, ty, tz]}]}
//     cam_t is WiLoR's full-image camera translation (metres): with MANO's output frame,
//     T_cam_wrist = (R_global, J_0(β) + cam_t). focal_length is the full-image focal length WiLoR
//     assumed (5000 / 256 · max(W, H) in its demo); it only matters for comparing with the real
//     intrinsics (the Z-only ICP corrects the depth that follows from it).
// Torch-free.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "render/camera.hpp"

namespace hgf::deploy {

struct HandDetection {
  bool right = true;
  std::array<double, 4> box{};  // x0, y0, x1, y1 in full-image pixels
  double score = 1.0;
  Eigen::Matrix3d global_orient = Eigen::Matrix3d::Identity();
  std::array<Eigen::Matrix3d, 15> hand_pose;  // MANO joint order, relative rotations
  std::array<double, 10> betas{};
  Eigen::Vector3d cam_t = Eigen::Vector3d::Zero();
  // θ as 45 axis-angle values (the network input layout).
  std::array<double, 45> pose_axis_angle() const;
};

struct HandsFile {
  std::optional<std::array<int, 2>> image_size;
  std::optional<double> focal_length;
  std::vector<HandDetection> hands;
};

// boxes_only: the file gives only is_right, box and score per hand (a TorchScript reconstructor,
// deploy/reconstructor.hpp, computes the rest); reconstruction fields in it are then an error.
HandsFile parse_hands(const nlohmann::json& j, const std::string& where, bool boxes_only = false);
HandsFile load_hands(const std::string& path, bool boxes_only = false);

render::Intrinsics parse_intrinsics(const nlohmann::json& j, const std::string& where);
render::Intrinsics load_intrinsics(const std::string& path);
Eigen::Matrix4d load_extrinsics(const std::string& path);  // the file's "T_base_cam"

// Reads a JSON file; a missing file or a syntax error is an hgf::Error naming the path.
nlohmann::json read_json(const std::string& path);

}  // namespace hgf::deploy
