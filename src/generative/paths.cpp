#include "generative/paths.hpp"

#include "core/error.hpp"
#include "geometry/igso3.hpp"
#include "geometry/so3.hpp"

namespace hgf::generative {

Prior sample_prior(int64_t B, const PriorOptions& o, const at::TensorOptions& opts,
                   c10::optional<at::Generator> gen) {
  Prior x;
  x.p0 = at::randn({B, 3}, gen, opts) * o.sigma_p;
  if (o.rot_eps > 0)
    x.R0 = so3::exp(
        igso3::sample(at::full({B}, o.rot_eps, opts.dtype(at::kDouble)), gen).to(opts.dtype()));
  else
    x.R0 = so3::random({B}, opts, gen);
  return x;
}

FlowSample flow_path(const Prior& x0, const at::Tensor& p1, const at::Tensor& R1,
                     const at::Tensor& t) {
  check(t.dim() == 1 && t.size(0) == p1.size(0), "flow_path", "t must be [B]");
  FlowSample s;
  s.t = t;
  const auto tt = t.unsqueeze(1);
  s.p_t = (1 - tt) * x0.p0 + tt * p1;
  s.dp = p1 - x0.p0;
  s.omega = so3::rminus(R1, x0.R0);  // Log(R0ᵀ R1)
  s.R_t = so3::rplus(x0.R0, tt * s.omega);
  return s;
}

ScoreSample score_perturb(const at::Tensor& p, const at::Tensor& R, const at::Tensor& t,
                          const ScoreOptions& o, c10::optional<at::Generator> gen) {
  check(t.dim() == 1 && t.size(0) == p.size(0), "score_perturb", "t must be [B]");
  check(o.alpha_p > 0 && o.alpha_q > 0, "score_perturb", "alpha_p and alpha_q must be positive");
  ScoreSample s;
  s.t = t;
  s.sigma_p = (o.alpha_p * t).sqrt();
  const auto eps = (0.5 * o.alpha_q * t).clamp(igso3::kMinEps, igso3::kMaxEps);
  s.sigma_r = (2 * eps).sqrt();
  const auto z = at::randn(p.sizes(), gen, p.options());
  const auto dp = z * s.sigma_p.unsqueeze(1);
  s.p_t = p + dp;
  s.score_p = -dp / (s.sigma_p * s.sigma_p).unsqueeze(1);
  const auto phi = igso3::sample(eps.to(at::kDouble), gen).to(p.dtype());  // body-frame noise
  s.R_t = so3::rplus(R, phi);
  s.score_r = igso3::score(phi, eps.to(phi.dtype()));
  s.target_p = -z;  // σ_p s_p
  s.target_r = s.score_r * s.sigma_r.unsqueeze(1);
  return s;
}

}  // namespace hgf::generative
