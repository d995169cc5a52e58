#include "geometry/se3.hpp"

#include <ATen/ATen.h>

#include "core/error.hpp"
#include "geometry/detail.hpp"
#include "geometry/so3.hpp"

namespace hgf::se3 {

using geometry_detail::check_tensor;
using geometry_detail::lead;
using geometry_detail::with_tail;

at::Tensor from_rt(const at::Tensor& R, const at::Tensor& p) {
  check_tensor(R, {3, 3}, "se3::from_rt(R)");
  check_tensor(p, {3}, "se3::from_rt(p)");
  auto batch = at::infer_size(lead(R, 2), lead(p, 1));
  const auto Rb = R.expand(with_tail(batch, {3, 3}));
  const auto pb = p.expand(with_tail(batch, {3})).unsqueeze(-1);
  const auto top = at::cat({Rb, pb}, -1);  // [..., 3, 4]
  auto bottom = at::zeros(with_tail(batch, {1, 4}), R.options());
  bottom.select(-1, 3).fill_(1);
  return at::cat({top, bottom}, -2);
}

at::Tensor rotation(const at::Tensor& T) {
  check_tensor(T, {4, 4}, "se3::rotation");
  return T.narrow(-2, 0, 3).narrow(-1, 0, 3);
}
at::Tensor translation(const at::Tensor& T) {
  check_tensor(T, {4, 4}, "se3::translation");
  return T.narrow(-2, 0, 3).select(-1, 3);
}

at::Tensor compose(const at::Tensor& T1, const at::Tensor& T2) {
  return at::matmul(T1, T2);
}

at::Tensor inverse(const at::Tensor& T) {
  const auto Rt = rotation(T).transpose(-1, -2);
  return from_rt(Rt, -so3::act(Rt, translation(T)));
}

at::Tensor act(const at::Tensor& T, const at::Tensor& x) {
  return so3::act(rotation(T), x) + translation(T);
}

at::Tensor exp(const at::Tensor& xi) {
  check_tensor(xi, {6}, "se3::exp");
  const auto rho = xi.narrow(-1, 0, 3), phi = xi.narrow(-1, 3, 3);
  return from_rt(so3::exp(phi), so3::act(so3::ljac(phi), rho));
}

at::Tensor log(const at::Tensor& T) {
  const auto phi = so3::log(rotation(T));
  return at::cat({so3::act(so3::ljac_inv(phi), translation(T)), phi}, -1);
}

at::Tensor rplus(const at::Tensor& T, const at::Tensor& xi) {
  return se3::compose(T, se3::exp(xi));
}
at::Tensor rminus(const at::Tensor& T1, const at::Tensor& T0) {
  return se3::log(se3::compose(se3::inverse(T0), T1));
}

at::Tensor adjoint(const at::Tensor& T) {
  const auto R = rotation(T);
  const auto pR = at::matmul(so3::hat(translation(T)), R);
  const auto Z = at::zeros_like(R);
  return at::cat({at::cat({R, pR}, -1), at::cat({Z, R}, -1)}, -2);
}

at::Tensor identity(at::IntArrayRef batch, const at::TensorOptions& opts) {
  return at::eye(4, opts).expand(with_tail(batch.vec(), {4, 4})).clone();
}

PoseSet to_pose_set(const at::Tensor& T) {
  check(T.dim() == 3 && T.size(1) == 4 && T.size(2) == 4, "to_pose_set", "poses must be [M, 4, 4]");
  const auto c = T.to(at::kDouble).contiguous();
  PoseSet out(static_cast<size_t>(c.size(0)));
  const double* d = c.data_ptr<double>();
  for (size_t k = 0; k < out.size(); ++k)
    for (int r = 0; r < 4; ++r)
      for (int q = 0; q < 4; ++q) out[k](r, q) = d[k * 16 + static_cast<size_t>(r * 4 + q)];
  return out;
}

}  // namespace hgf::se3
