// Internal helpers of geometry/: dtype checks and the small-angle machinery shared by
// so3.cpp and igso3.cpp. Not part of the public API.
#pragma once

#include <ATen/ATen.h>

#include <string>
#include <vector>

namespace hgf::geometry_detail {

// Throws hgf::Error unless t is float32/float64 with last dims == `shape_tail`.
void check_tensor(const at::Tensor& t, std::initializer_list<int64_t> shape_tail,
                  const char* where);

// The leading ("batch") sizes of t, without its last k dims.
inline std::vector<int64_t> lead(const at::Tensor& t, int64_t k) {
  return {t.sizes().begin(), t.sizes().end() - k};
}
// batch + tail, e.g. with_tail(lead(phi, 1), {3, 3}).
inline std::vector<int64_t> with_tail(std::vector<int64_t> batch,
                                      std::initializer_list<int64_t> tail) {
  batch.insert(batch.end(), tail.begin(), tail.end());
  return batch;
}

// θ² below which the Taylor branches are used. The direct formulas lose ~6·eps/θ² relative
// accuracy to cancellation (e.g. (θ - sin θ)/θ³); Taylor series through θ⁸ are exact to
// the dtype's precision below these thresholds (float64: θ < 0.1, float32: θ < 0.6).
double small_angle_sq(at::ScalarType dtype);

// Evaluates a coefficient a(θ) that is smooth and even in θ: `taylor` (a polynomial in θ²)
// where θ² < small_angle_sq, `direct(θ)` elsewhere, with θ made safe in the unused branch
// so that autograd never sees 0/0 (the classic torch.where NaN-gradient trap).
template <class Taylor, class Direct>
at::Tensor even_coefficient(const at::Tensor& theta2, Taylor taylor, Direct direct) {
  const auto small = theta2 < small_angle_sq(theta2.scalar_type());
  const auto safe2 = at::where(small, at::ones_like(theta2), theta2);
  return at::where(small, taylor(theta2), direct(at::sqrt(safe2)));
}

// The hat² coefficient of Jl⁻¹, 1/θ² - cot(θ/2)/(2θ) (so3.cpp), of θ² [...]. igso3.cpp uses
// it too: θ·coef_ljac_inv(θ²) = 1/θ - ½cot(θ/2) without the 1/θ cancellation.
at::Tensor coef_ljac_inv(const at::Tensor& theta2);

}  // namespace hgf::geometry_detail
