#include "geometry/so3.hpp"

#include <ATen/ATen.h>

#include <cmath>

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
namespace {

// R Exp(τ) row by row for contiguous CPU tensors: the formulas of exp() and series() (the same
// Taylor threshold and polynomials), written as one loop. A sampling step's update of 100
// rotations was ~25 tensor operations, each a dispatch and an allocation for nine numbers a
// row; the loop does the arithmetic of all rows in a few microseconds.
template <class T>
void rplus_rows(const T* R, const T* tau, T* out, int64_t n, T small2) {
  for (int64_t r = 0; r < n; ++r, R += 9, tau += 3, out += 9) {
    const T x = tau[0], y = tau[1], z = tau[2];
    const T t2 = x * x + y * y + z * z;
    T a, b;
    if (t2 < small2) {
      a = 1 - t2 / 6 * (1 - t2 / 20 * (1 - t2 / 42 * (1 - t2 / 72)));
      b = T(0.5) * (1 - t2 / 12 * (1 - t2 / 30 * (1 - t2 / 56 * (1 - t2 / 90))));
    } else {
      const T t = std::sqrt(t2), s = std::sin(t / 2);
      a = std::sin(t) / t;
      b = 2 * s * s / (t * t);
    }
    // Exp = I (1 - b θ²) + a hat(τ) + b τ τᵀ
    const T d = 1 - b * t2;
    const T E[9] = {d + b * x * x,      -a * z + b * x * y, a * y + b * x * z,
                    a * z + b * y * x,  d + b * y * y,      -a * x + b * y * z,
                    -a * y + b * z * x, a * x + b * z * y,  d + b * z * z};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        out[3 * i + j] = R[3 * i] * E[j] + R[3 * i + 1] * E[3 + j] + R[3 * i + 2] * E[6 + j];
  }
}

}  // namespace

at::Tensor rplus(const at::Tensor& R, const at::Tensor& tau) {
  return at::matmul(R, so3::exp(tau));
}

at::Tensor rplus_fast(const at::Tensor& R, const at::Tensor& tau) {
  // The loop serves what the solvers pass (CPU, float32/64, contiguous, one τ per R, nothing
  // to differentiate); everything else takes rplus.
  const bool loop =
      R.device().is_cpu() && tau.device().is_cpu() && R.scalar_type() == tau.scalar_type() &&
      (R.scalar_type() == at::kFloat || R.scalar_type() == at::kDouble) && R.is_contiguous() &&
      tau.is_contiguous() && R.dim() >= 2 && tau.dim() >= 1 && R.size(-1) == 3 && R.size(-2) == 3 &&
      tau.size(-1) == 3 && R.sizes().slice(0, R.dim() - 2) == tau.sizes().slice(0, tau.dim() - 1) &&
      !(at::GradMode::is_enabled() && (R.requires_grad() || tau.requires_grad()));
  if (!loop) return rplus(R, tau);
  auto out = at::empty_like(R);
  const int64_t n = tau.numel() / 3;
  const double small2 = geometry_detail::small_angle_sq(R.scalar_type());
  if (R.scalar_type() == at::kFloat)
    rplus_rows<float>(R.data_ptr<float>(), tau.data_ptr<float>(), out.data_ptr<float>(), n,
                      static_cast<float>(small2));
  else
    rplus_rows<double>(R.data_ptr<double>(), tau.data_ptr<double>(), out.data_ptr<double>(), n,
                       small2);
  return out;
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
