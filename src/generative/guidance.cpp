#include "generative/guidance.hpp"

#include "core/error.hpp"

namespace hgf::generative {

namespace {
at::Tensor axis(const std::array<double, 3>& a, const at::Tensor& like) {
  return at::tensor({a[0], a[1], a[2]}, like.options().dtype(at::kDouble)).to(like.dtype());
}
}  // namespace

at::Tensor approach_alignment(const at::Tensor& R, const ApproachGuidance& g) {
  check(R.dim() == 3 && R.size(1) == 3 && R.size(2) == 3, "approach_alignment",
        "R must be [N, 3, 3]");
  return at::matmul(R, axis(g.approach_axis, R)).matmul(axis(g.palm_axis, R));
}

at::Tensor approach_gradient(const at::Tensor& R, const ApproachGuidance& g) {
  check(R.dim() == 3 && R.size(1) == 3 && R.size(2) == 3, "approach_gradient",
        "R must be [N, 3, 3]");
  const auto local_palm = at::matmul(R.transpose(1, 2), axis(g.palm_axis, R));  // Rᵀ e_app
  const auto ea = axis(g.approach_axis, R).expand_as(local_palm);
  return at::cross(ea, local_palm, 1);
}

at::Tensor apply_approach_guidance(const at::Tensor& w, const at::Tensor& R,
                                   const ApproachGuidance& g) {
  if (!g.enabled || g.weight == 0) return w;
  const auto active = (approach_alignment(R, g) < g.threshold).to(w.dtype()).unsqueeze(1);
  return w + g.weight * active * approach_gradient(R, g);
}

r3so3::Tangent cfg_combine(const r3so3::Tangent& cond, const r3so3::Tangent& uncond, double w) {
  return {(1 - w) * uncond.v + w * cond.v, (1 - w) * uncond.w + w * cond.w};
}

}  // namespace hgf::generative
