// SO(3) on Eigen matrices, for the torch-free code (parsers, EMD, ranking, example frames): the
// same maps as geometry/so3.hpp's tensor functions, overloaded on Eigen types. Header-only.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cmath>

namespace hgf::so3 {

// Exp of a rotation vector w (radians): rotation by |w| about w / |w| (identity below 1e-15).
inline Eigen::Matrix3d exp(const Eigen::Vector3d& w) {
  const double n = w.norm();
  if (n < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(n, w / n).toRotationMatrix();
}

// Log(R) as a rotation vector (angle in [0, π] times the unit axis), through Eigen's
// angle-axis: the inverse of exp above.
inline Eigen::Vector3d log(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

// |Log(R)| in [0, π], as atan2 of the antisymmetric part and the trace: accurate near 0 and π,
// where acos((tr R - 1) / 2) loses half the digits.
inline double angle(const Eigen::Matrix3d& R) {
  const double s =
      0.5 * Eigen::Vector3d(R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1)).norm();
  const double c = 0.5 * (R.trace() - 1);
  return std::atan2(s, c);
}

}  // namespace hgf::so3
