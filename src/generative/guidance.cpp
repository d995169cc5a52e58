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

namespace {

// w + weight [c < threshold] (e_a × Rᵀ e_palm), c = e_palmᵀ R e_a, row by row: the formulas of
// approach_alignment and approach_gradient as one loop over contiguous CPU rows (a sampling
// step's guidance was ~15 tensor operations on three numbers a row).
template <class T>
at::Tensor guided_rows(const at::Tensor& w, const at::Tensor& R, const ApproachGuidance& g) {
  auto out = w.clone();
  const T* r = R.data_ptr<T>();
  T* o = out.data_ptr<T>();
  const T ea[3] = {T(g.approach_axis[0]), T(g.approach_axis[1]), T(g.approach_axis[2])};
  const T ep[3] = {T(g.palm_axis[0]), T(g.palm_axis[1]), T(g.palm_axis[2])};
  const T thr = T(g.threshold), k = T(g.weight);
  for (int64_t n = 0; n < w.size(0); ++n, r += 9, o += 3) {
    T c = 0, lp[3];
    for (int i = 0; i < 3; ++i)
      c += (r[3 * i] * ea[0] + r[3 * i + 1] * ea[1] + r[3 * i + 2] * ea[2]) * ep[i];
    if (!(c < thr)) continue;
    for (int j = 0; j < 3; ++j) lp[j] = r[j] * ep[0] + r[3 + j] * ep[1] + r[6 + j] * ep[2];
    o[0] += k * (ea[1] * lp[2] - ea[2] * lp[1]);
    o[1] += k * (ea[2] * lp[0] - ea[0] * lp[2]);
    o[2] += k * (ea[0] * lp[1] - ea[1] * lp[0]);
  }
  return out;
}

}  // namespace

at::Tensor apply_approach_guidance(const at::Tensor& w, const at::Tensor& R,
                                   const ApproachGuidance& g) {
  if (!g.enabled || g.weight == 0) return w;
  // The loop serves sampling (CPU, float32/64, contiguous, nothing to differentiate); anything
  // else takes the tensor formulas.
  const bool loop = w.device().is_cpu() && R.device().is_cpu() &&
                    w.scalar_type() == R.scalar_type() &&
                    (w.scalar_type() == at::kFloat || w.scalar_type() == at::kDouble) &&
                    w.is_contiguous() && R.is_contiguous() && w.dim() == 2 && w.size(1) == 3 &&
                    R.dim() == 3 && R.size(0) == w.size(0) && R.size(1) == 3 && R.size(2) == 3 &&
                    !(at::GradMode::is_enabled() && (w.requires_grad() || R.requires_grad()));
  if (loop)
    return w.scalar_type() == at::kFloat ? guided_rows<float>(w, R, g)
                                         : guided_rows<double>(w, R, g);
  const auto active = (approach_alignment(R, g) < g.threshold).to(w.dtype()).unsqueeze(1);
  return w + g.weight * active * approach_gradient(R, g);
}

r3so3::Tangent cfg_combine(const r3so3::Tangent& cond, const r3so3::Tangent& uncond, double w) {
  return {(1 - w) * uncond.v + w * cond.v, (1 - w) * uncond.w + w * cond.w};
}

}  // namespace hgf::generative
