#include "geometry/pose_io.hpp"

#include <Eigen/LU>

#include "core/error.hpp"

namespace hgf {

nlohmann::json pose_to_json(const Eigen::Matrix4d& T) {
  nlohmann::json j = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) j.push_back({T(r, 0), T(r, 1), T(r, 2), T(r, 3)});
  return j;
}

Eigen::Matrix4d pose_from_json(const nlohmann::json& j, const std::string& where) {
  check(j.is_array() && j.size() == 4, where, "a pose must be a 4x4 array of numbers");
  Eigen::Matrix4d T;
  for (int r = 0; r < 4; ++r) {
    const auto& row = j[static_cast<size_t>(r)];
    check(row.is_array() && row.size() == 4, where, "a pose must be a 4x4 array of numbers");
    for (int c = 0; c < 4; ++c) {
      const auto& x = row[static_cast<size_t>(c)];
      check(x.is_number(), where, "a pose must be a 4x4 array of numbers");
      T(r, c) = x.get<double>();
    }
  }
  check(T.allFinite(), where, "the pose has a NaN or infinite entry");
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  check((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-4 &&
            R.determinant() > 0,
        where, "the rotation block is not a rotation (RᵀR = I, det = +1, tolerance 1e-4)");
  check(T(3, 0) == 0 && T(3, 1) == 0 && T(3, 2) == 0 && T(3, 3) == 1, where,
        "the last row of a pose must be (0, 0, 0, 1)");
  return T;
}

}  // namespace hgf
