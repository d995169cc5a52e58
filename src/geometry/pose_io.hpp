// Rigid poses as the files and the torch-free code see them: Eigen 4x4 matrices T_a_b (frame b
// -> frame a, metres), sets of them, and their JSON form (row-major 4x4 arrays). Torch-free, so
// every parser can use it (fuzz/). Tensor batches convert with se3::to_pose_set (geometry/se3.hpp).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace hgf {

using PoseSet = std::vector<Eigen::Matrix4d>;

nlohmann::json pose_to_json(const Eigen::Matrix4d& T);
// Checks shape (4x4 numbers), finiteness, a rotation block with RᵀR = I and det +1 (1e-4) and
// the last row (0, 0, 0, 1); errors name `where`.
Eigen::Matrix4d pose_from_json(const nlohmann::json& j, const std::string& where);

}  // namespace hgf
