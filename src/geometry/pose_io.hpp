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
// A rotation read from a file: within `tolerance` (max |RᵀR - I|) and with det > 0 it is
// projected onto SO(3) (the polar factor U Vᵀ of its SVD; an exact rotation comes back bit for
// bit); otherwise "<where>: <what> is not a rotation matrix (max |RᵀR - I| = …, det = …; …)".
Eigen::Matrix3d checked_rotation(const Eigen::Matrix3d& R, double tolerance,
                                 const std::string& where, const std::string& what);
// Checks shape (4x4 numbers), finiteness, a rotation block with RᵀR = I and det +1 (to
// limits::kRotationTolerance; within it the block is projected onto SO(3)), a translation of
// at most limits::kMaxTranslation metres, and the last row (0, 0, 0, 1); errors name `where`.
Eigen::Matrix4d pose_from_json(const nlohmann::json& j, const std::string& where);

}  // namespace hgf
