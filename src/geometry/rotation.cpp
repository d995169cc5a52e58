#include "geometry/rotation.hpp"

#include <ATen/ATen.h>

#include "core/error.hpp"
#include "geometry/detail.hpp"

namespace hgf {

using geometry_detail::check_tensor;
using geometry_detail::lead;
using geometry_detail::with_tail;

namespace geometry_detail {

void check_tensor(const at::Tensor& t, std::initializer_list<int64_t> shape_tail,
                  const char* where) {
  check(t.defined(), where, "tensor is undefined");
  check(t.scalar_type() == at::kFloat || t.scalar_type() == at::kDouble, where,
        std::string("expected a float32 or float64 tensor, got ") +
            std::string(c10::toString(t.scalar_type())));
  const auto n = static_cast<int64_t>(shape_tail.size());
  bool ok = t.dim() >= n;
  if (ok) {
    int64_t i = t.dim() - n;
    for (const int64_t s : shape_tail) ok = ok && t.size(i++) == s;
  }
  if (!ok) {
    std::string want = "[...";
    for (const int64_t s : shape_tail) want += ", " + std::to_string(s);
    check(false, where, "expected shape " + want + "], got " + c10::str(t.sizes()));
  }
}

double small_angle_sq(at::ScalarType dtype) {
  return dtype == at::kDouble ? 1e-2 : 0.36;
}

// The cot form stays finite at θ = π where the textbook (1 + cos θ)/(2θ sin θ) is 0/0.
// Taylor terms from cot x = 1/x - x/3 - x³/45 - 2x⁵/945 - x⁷/4725 - 2x⁹/93555.
at::Tensor coef_ljac_inv(const at::Tensor& t2) {
  return even_coefficient(
      t2,
      [](const at::Tensor& x) {
        return 1.0 / 12 + x * (1.0 / 720 + x * (1.0 / 30240 + x * (1.0 / 1209600 + x / 47900160)));
      },
      [](const at::Tensor& t) {
        const auto h = t / 2;
        return 1 / (t * t) - at::cos(h) / (at::sin(h) * 2 * t);
      });
}

}  // namespace geometry_detail

namespace quat {

at::Tensor multiply(const at::Tensor& q1, const at::Tensor& q2) {
  check_tensor(q1, {4}, "quat::multiply");
  check_tensor(q2, {4}, "quat::multiply");
  const auto w1 = q1.narrow(-1, 0, 1), v1 = q1.narrow(-1, 1, 3);
  const auto w2 = q2.narrow(-1, 0, 1), v2 = q2.narrow(-1, 1, 3);
  const auto w = w1 * w2 - (v1 * v2).sum(-1, true);
  const auto v = w1 * v2 + w2 * v1 + at::linalg_cross(v1.expand_as(v2), v2.expand_as(v1), -1);
  return at::cat({w, v}, -1);
}

at::Tensor conjugate(const at::Tensor& q) {
  check_tensor(q, {4}, "quat::conjugate");
  return at::cat({q.narrow(-1, 0, 1), -q.narrow(-1, 1, 3)}, -1);
}

at::Tensor normalize(const at::Tensor& q) {
  check_tensor(q, {4}, "quat::normalize");
  const auto n = q / q.norm(2, -1, true);
  return at::where(n.narrow(-1, 0, 1) < 0, -n, n);
}

at::Tensor to_matrix(const at::Tensor& q) {
  check_tensor(q, {4}, "quat::to_matrix");
  const auto w = q.select(-1, 0), x = q.select(-1, 1), y = q.select(-1, 2), z = q.select(-1, 3);
  const auto s = 2 / (q * q).sum(-1);  // normalises implicitly
  const auto R = at::stack({1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w),
                            s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w),
                            s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)},
                           -1);
  return R.view(with_tail(lead(q, 1), {3, 3}));
}

at::Tensor from_matrix(const at::Tensor& R) {
  check_tensor(R, {3, 3}, "quat::from_matrix");
  auto m = [&](int i, int j) { return R.select(-2, i).select(-1, j); };
  const auto r00 = m(0, 0), r11 = m(1, 1), r22 = m(2, 2);
  // 4·(w², x², y², z²); exactly one of them is >= 1 for a rotation matrix (they sum to 4).
  const auto sq4 = at::stack(
      {1 + r00 + r11 + r22, 1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22}, -1);
  // Clamped sqrt: the unused candidates must not produce infinite gradients.
  const auto abs2 = at::sqrt(at::clamp_min(sq4, 1e-12));  // 2|w|, 2|x|, 2|y|, 2|z|
  const auto a = m(2, 1) - m(1, 2), b = m(0, 2) - m(2, 0), c = m(1, 0) - m(0, 1);
  const auto d = m(1, 0) + m(0, 1), e = m(0, 2) + m(2, 0), f = m(1, 2) + m(2, 1);
  // Row k: 4·q_k·q, i.e. the quaternion scaled by 4 q_k, from the off-diagonal sums.
  const auto cand = at::stack(
      {at::stack({sq4.select(-1, 0), a, b, c}, -1), at::stack({a, sq4.select(-1, 1), d, e}, -1),
       at::stack({b, d, sq4.select(-1, 2), f}, -1), at::stack({c, e, f, sq4.select(-1, 3)}, -1)},
      -2);
  const auto scaled = cand / (2 * at::clamp_min(abs2, 0.1)).unsqueeze(-1);
  const auto best = sq4.argmax(-1, true);  // [..., 1]
  const auto idx = best.unsqueeze(-1).expand(with_tail(lead(R, 2), {1, 4}));
  const auto q = scaled.gather(-2, idx).squeeze(-2);
  return normalize(q);
}

at::Tensor from_rotvec(const at::Tensor& phi) {
  check_tensor(phi, {3}, "quat::from_rotvec");
  const auto t2 = (phi * phi).sum(-1, true);
  // sin(θ/2)/θ, smooth and even in θ.
  const auto k = geometry_detail::even_coefficient(
      t2, [](const at::Tensor& x) { return 0.5 * (1 - x / 24 * (1 - x / 80 * (1 - x / 168))); },
      [](const at::Tensor& t) { return at::sin(t / 2) / t; });
  const auto w = geometry_detail::even_coefficient(
      t2, [](const at::Tensor& x) { return 1 - x / 8 * (1 - x / 48 * (1 - x / 120)); },
      [](const at::Tensor& t) { return at::cos(t / 2); });
  return normalize(at::cat({w, k * phi}, -1));
}

at::Tensor to_rotvec(const at::Tensor& q_in) {
  check_tensor(q_in, {4}, "quat::to_rotvec");
  const auto q = normalize(q_in);
  const auto w = q.narrow(-1, 0, 1), v = q.narrow(-1, 1, 3);
  const auto s2 = (v * v).sum(-1, true);
  // θ/|v| = 2 atan2(|v|, w)/|v|. Near |v| = 0 (w ≈ 1) use the series of 2 atan(x)/x in
  // x² = |v|²/w²; near θ = π (w ≈ 0) the atan2 form is exact.
  // atan(x)/x has no cancellation in value; the branch only keeps its gradient accurate.
  const double thr = q.scalar_type() == at::kDouble ? 1e-6 : 1e-3;
  const auto small = s2 < thr;
  const auto s2safe = at::where(small, at::ones_like(s2), s2);
  const auto s = at::sqrt(s2safe);
  const auto x2 = s2 / (w * w);
  const auto taylor = 2 / w * (1 - x2 * (1.0 / 3 - x2 * (1.0 / 5 - x2 / 7)));
  const auto direct = 2 * at::atan2(s, w) / s;
  return at::where(small, taylor, direct) * v;
}

}  // namespace quat

namespace rot6d {

at::Tensor from_matrix(const at::Tensor& R) {
  check_tensor(R, {3, 3}, "rot6d::from_matrix");
  return at::cat({R.select(-1, 0), R.select(-1, 1)}, -1);
}

at::Tensor to_matrix(const at::Tensor& d6) {
  check_tensor(d6, {6}, "rot6d::to_matrix");
  const auto a1 = d6.narrow(-1, 0, 3), a2 = d6.narrow(-1, 3, 3);
  const auto b1 = a1 / a1.norm(2, -1, true);
  const auto u2 = a2 - (b1 * a2).sum(-1, true) * b1;
  const auto b2 = u2 / u2.norm(2, -1, true);
  const auto b3 = at::linalg_cross(b1, b2, -1);
  return at::stack({b1, b2, b3}, -1);  // columns
}

}  // namespace rot6d
}  // namespace hgf
