#include "geometry/r3so3.hpp"

#include <ATen/ATen.h>

#include "core/error.hpp"
#include "geometry/detail.hpp"
#include "geometry/se3.hpp"
#include "geometry/so3.hpp"

namespace hgf::r3so3 {

using geometry_detail::check_tensor;

namespace {

void check_pose(const Pose& g, const char* where) {
  check_tensor(g.p, {3}, where);
  check_tensor(g.R, {3, 3}, where);
}

// |x|, with a zero (not NaN) gradient at x = 0.
at::Tensor safe_norm(const at::Tensor& x) {
  const auto d2 = (x * x).sum(-1);
  const auto pos = d2 > 0;
  return at::where(pos, at::sqrt(at::where(pos, d2, at::ones_like(d2))), at::zeros_like(d2));
}

}  // namespace

Pose rplus(const Pose& g, const Tangent& d, TranslationFrame frame) {
  check_pose(g, "r3so3::rplus");
  const auto dp = frame == TranslationFrame::Body ? so3::act(g.R, d.v) : d.v;
  return {g.p + dp, so3::rplus(g.R, d.w)};
}

Tangent rminus(const Pose& g1, const Pose& g0, TranslationFrame frame) {
  check_pose(g1, "r3so3::rminus(g1)");
  check_pose(g0, "r3so3::rminus(g0)");
  const auto dp = g1.p - g0.p;
  const auto v = frame == TranslationFrame::Body ? so3::act(so3::inverse(g0.R), dp) : dp;
  return {v, so3::rminus(g1.R, g0.R)};
}

Pose interpolate(const Pose& g0, const Pose& g1, const at::Tensor& t) {
  const auto d = rminus(g1, g0, TranslationFrame::Parent);
  const auto tt = t.unsqueeze(-1);
  return rplus(g0, {tt * d.v, tt * d.w}, TranslationFrame::Parent);
}

at::Tensor rotation_distance(const Pose& g1, const Pose& g2) {
  check_pose(g1, "r3so3::distance(g1)");
  check_pose(g2, "r3so3::distance(g2)");
  return safe_norm(so3::rminus(g2.R, g1.R));
}

at::Tensor translation_distance(const Pose& g1, const Pose& g2) {
  check_pose(g1, "r3so3::distance(g1)");
  check_pose(g2, "r3so3::distance(g2)");
  return safe_norm(g1.p - g2.p);
}

at::Tensor distance(const Pose& g1, const Pose& g2, double rot_weight) {
  check_pose(g1, "r3so3::distance(g1)");
  check_pose(g2, "r3so3::distance(g2)");
  const auto both = at::broadcast_tensors({so3::rminus(g2.R, g1.R) * rot_weight, g1.p - g2.p});
  return safe_norm(at::cat(both, -1));
}

Pose from_matrix(const at::Tensor& T) {
  return {se3::translation(T), se3::rotation(T)};
}
at::Tensor to_matrix(const Pose& g) {
  return se3::from_rt(g.R, g.p);
}

}  // namespace hgf::r3so3
