#include "geometry/pose_io.hpp"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <cstdio>

#include "core/error.hpp"
#include "core/limits.hpp"

namespace hgf {

nlohmann::json pose_to_json(const Eigen::Matrix4d& T) {
  nlohmann::json j = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) j.push_back({T(r, 0), T(r, 1), T(r, 2), T(r, 3)});
  return j;
}

Eigen::Matrix3d checked_rotation(const Eigen::Matrix3d& R, double tolerance,
                                 const std::string& where, const std::string& what) {
  const double err = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det = R.determinant();
  char buf[160];
  std::snprintf(buf, sizeof buf,
                "is not a rotation matrix (max |RᵀR - I| = %.3g, det = %.6g; need det = +1 and "
                "at most %g)",
                err, det, tolerance);
  check(std::isfinite(err) && err <= tolerance && det > 0, where,
        (what.empty() ? "" : what + " ") + buf);
  if (err <= 1e-12) return R;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return svd.matrixU() * svd.matrixV().transpose();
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
  T.topLeftCorner<3, 3>() = checked_rotation(T.topLeftCorner<3, 3>(), limits::kRotationTolerance,
                                             where, "the rotation block");
  check(T(3, 0) == 0 && T(3, 1) == 0 && T(3, 2) == 0 && T(3, 3) == 1, where,
        "the last row of a pose must be (0, 0, 0, 1)");
  const double t = T.topRightCorner<3, 1>().norm();
  check(t <= limits::kMaxTranslation, where,
        "the translation is " + std::to_string(t) + " m long, beyond " +
            std::to_string(limits::kMaxTranslation) + " m (metres expected; millimetres given?)");
  return T;
}

}  // namespace hgf
