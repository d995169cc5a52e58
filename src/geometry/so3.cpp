#include "geometry/so3.hpp"

#include <ATen/ATen.h>

#include "core/error.hpp"
#include "geometry/detail.hpp"
#include "geometry/rotation.hpp"

namespace hgf::so3 {

using geometry_detail::check_tensor;
using geometry_detail::even_coefficient;
using geometry_detail::lead;
using geometry_detail::with_tail;

namespace {

at::Tensor sq_norm(const at::Tensor& phi) {
  return (phi * phi).sum(-1);
}

// (sin θ)/θ
at::Tensor coef_a(const at::Tensor& t2) {
  return even_coefficient(
      t2,
      [](const at::Tensor& x) { return 1 - x / 6 * (1 - x / 20 * (1 - x / 42 * (1 - x / 72))); },
      [](const at::Tensor& t) { return at::sin(t) / t; });
}
// (1 - cos θ)/θ², evaluated as 2 sin²(θ/2)/θ² to avoid the 1 - cos cancellation.
at::Tensor coef_b(const at::Tensor& t2) {
  return even_coefficient(
      t2,
      [](const at::Tensor& x) {
        return 0.5 * (1 - x / 12 * (1 - x / 30 * (1 - x / 56 * (1 - x / 90))));
      },
      [](const at::Tensor& t) {
        const auto s = at::sin(t / 2);
        return 2 * s * s / (t * t);
      });
}
// (θ - sin θ)/θ³
at::Tensor coef_c(const at::Tensor& t2) {
  return even_coefficient(
      t2,
      [](const at::Tensor& x) {
        return (1.0 / 6) * (1 - x / 20 * (1 - x / 42 * (1 - x / 72 * (1 - x / 110))));
      },
      [](const at::Tensor& t) { return (t - at::sin(t)) / (t * t * t); });
}
at::Tensor eye_like(const at::Tensor& phi) {
  return at::eye(3, phi.options()).expand(with_tail(lead(phi, 1), {3, 3}));
}

// I + a·hat + b·hat², a and b of shape [...]. hat(φ)² = φφᵀ - |φ|² I is formed directly:
// a batched 3x3 matmul costs ~4x more than the whole rest of Exp.
at::Tensor series(const at::Tensor& phi, const at::Tensor& a, const at::Tensor& b) {
  const auto t2 = sq_norm(phi).unsqueeze(-1).unsqueeze(-1);
  const auto bb = b.unsqueeze(-1).unsqueeze(-1);
  const auto outer = phi.unsqueeze(-1) * phi.unsqueeze(-2);
  return eye_like(phi) * (1 - bb * t2) + a.unsqueeze(-1).unsqueeze(-1) * hat(phi) + bb * outer;
}

}  // namespace

at::Tensor hat(const at::Tensor& phi) {
  check_tensor(phi, {3}, "so3::hat");
  const auto x = phi.select(-1, 0), y = phi.select(-1, 1), z = phi.select(-1, 2);
  const auto o = at::zeros_like(x);
  return at::stack({o, -z, y, z, o, -x, -y, x, o}, -1).view(with_tail(lead(phi, 1), {3, 3}));
}

at::Tensor vee(const at::Tensor& M) {
  check_tensor(M, {3, 3}, "so3::vee");
  const auto x = M.select(-2, 2).select(-1, 1) - M.select(-2, 1).select(-1, 2);
  const auto y = M.select(-2, 0).select(-1, 2) - M.select(-2, 2).select(-1, 0);
  const auto z = M.select(-2, 1).select(-1, 0) - M.select(-2, 0).select(-1, 1);
  return at::stack({x, y, z}, -1) / 2;
}

at::Tensor exp(const at::Tensor& phi) {
  check_tensor(phi, {3}, "so3::exp");
  const auto t2 = sq_norm(phi);
  return series(phi, coef_a(t2), coef_b(t2));
}

at::Tensor log(const at::Tensor& R) {
  check_tensor(R, {3, 3}, "so3::log");
  return quat::to_rotvec(quat::from_matrix(R));
}

at::Tensor compose(const at::Tensor& R1, const at::Tensor& R2) {
  return at::matmul(R1, R2);
}
at::Tensor inverse(const at::Tensor& R) {
  return R.transpose(-1, -2);
}
at::Tensor act(const at::Tensor& R, const at::Tensor& x) {
  return at::matmul(R, x.unsqueeze(-1)).squeeze(-1);
}
at::Tensor rplus(const at::Tensor& R, const at::Tensor& tau) {
  return at::matmul(R, so3::exp(tau));
}
at::Tensor rminus(const at::Tensor& R1, const at::Tensor& R0) {
  return so3::log(at::matmul(so3::inverse(R0), R1));
}
at::Tensor identity(at::IntArrayRef batch, const at::TensorOptions& opts) {
  return at::eye(3, opts).expand(with_tail(batch.vec(), {3, 3})).clone();
}

at::Tensor ljac(const at::Tensor& phi) {
  check_tensor(phi, {3}, "so3::ljac");
  const auto t2 = sq_norm(phi);
  return series(phi, coef_b(t2), coef_c(t2));
}
at::Tensor rjac(const at::Tensor& phi) {
  return ljac(-phi);
}
at::Tensor ljac_inv(const at::Tensor& phi) {
  check_tensor(phi, {3}, "so3::ljac_inv");
  const auto t2 = sq_norm(phi);
  return series(phi, at::full_like(t2, -0.5), geometry_detail::coef_ljac_inv(t2));
}
at::Tensor rjac_inv(const at::Tensor& phi) {
  return ljac_inv(-phi);
}

at::Tensor angle(const at::Tensor& R) {
  // |Log R| = 2 atan2(|v|, w) of the w >= 0 quaternion, stable at 0 and π.
  const auto q = quat::from_matrix(R);
  const auto v = q.narrow(-1, 1, 3);
  return 2 * at::atan2(at::sqrt((v * v).sum(-1)), q.select(-1, 0));
}

at::Tensor distance(const at::Tensor& R1, const at::Tensor& R2) {
  // Through log() rather than angle(): its Taylor branch keeps the gradient finite at R1 = R2.
  const auto phi = so3::log(at::matmul(so3::inverse(R1), R2));
  const auto d2 = sq_norm(phi);
  const auto pos = d2 > 0;
  return at::where(pos, at::sqrt(at::where(pos, d2, at::ones_like(d2))), at::zeros_like(d2));
}

at::Tensor orthonormalize(const at::Tensor& M) {
  check_tensor(M, {3, 3}, "so3::orthonormalize");
  auto [U, S, Vh] = at::linalg_svd(M, /*full_matrices=*/false);
  const auto det = at::linalg_det(at::matmul(U, Vh));
  // Flip the last singular direction where UVᵀ would be a reflection.
  const auto last = at::where(det < 0, -at::ones_like(det), at::ones_like(det));
  const auto D = at::cat({at::ones_like(S.narrow(-1, 0, 2)), last.unsqueeze(-1)}, -1);
  return at::matmul(U * D.unsqueeze(-2), Vh);
}

at::Tensor random(at::IntArrayRef batch, const at::TensorOptions& opts,
                  c10::optional<at::Generator> gen) {
  const auto g = at::randn(with_tail(batch.vec(), {4}), gen, opts);
  return quat::to_matrix(g);
}

}  // namespace hgf::so3
