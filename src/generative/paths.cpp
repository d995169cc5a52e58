#include "generative/paths.hpp"

#include <algorithm>
#include <cmath>

#include "core/error.hpp"
#include "geometry/igso3.hpp"
#include "geometry/se3.hpp"
#include "geometry/so3.hpp"

namespace hgf::generative {

r3so3::Pose sample_prior(int64_t B, const PriorOptions& o, const at::TensorOptions& opts,
                         c10::optional<at::Generator> gen) {
  r3so3::Pose x;
  x.p = at::randn({B, 3}, gen, opts) * o.sigma_p;
  if (o.rot_eps > 0)
    x.R = so3::exp(
        igso3::sample(at::full({B}, o.rot_eps, opts.dtype(at::kDouble)), gen).to(opts.dtype()));
  else
    x.R = so3::random({B}, opts, gen);
  return x;
}

FlowSample flow_path(const r3so3::Pose& x0, const r3so3::Pose& x1, const at::Tensor& t,
                     Coupling coupling) {
  check(t.dim() == 1 && t.size(0) == x1.p.size(0), "flow_path", "t must be [B]");
  FlowSample s;
  s.t = t;
  const auto tt = t.unsqueeze(1);
  if (coupling == Coupling::SE3) {
    // g_t = g0 Exp(t ξ): the body twist is constant along its one-parameter subgroup.
    const auto T0 = se3::from_rt(x0.R, x0.p);
    const auto xi = se3::rminus(se3::from_rt(x1.R, x1.p), T0);  // [B, 6] = (ρ, ω)
    s.velocity = {xi.slice(1, 0, 3), xi.slice(1, 3, 6)};
    s.x_t = r3so3::from_matrix(se3::rplus(T0, tt * xi));
    return s;
  }
  // The geodesic of r3so3::interpolate, written out because the targets are its by-products.
  // ((1 - t) p0 + t p1, not p0 + t (p1 - p0): the form the committed model was trained with.)
  s.velocity.v = x1.p - x0.p;
  s.velocity.w = so3::rminus(x1.R, x0.R);  // Log(R0ᵀ R1)
  s.x_t = {(1 - tt) * x0.p + tt * x1.p, so3::rplus(x0.R, tt * s.velocity.w)};
  return s;
}

ScoreSchedule::ScoreSchedule(const ScoreOptions& o) : o_(o) {
  check(o.alpha_p > 0 && o.alpha_q > 0, "score schedule", "alpha_p and alpha_q must be positive");
}
double ScoreSchedule::sigma_p(double t) const {
  return std::sqrt(o_.alpha_p * t);
}
double ScoreSchedule::eps(double t) const {
  return std::clamp(0.5 * o_.alpha_q * t, igso3::kMinEps, igso3::kMaxEps);
}
double ScoreSchedule::sigma_r(double t) const {
  return std::sqrt(2 * eps(t));
}
at::Tensor ScoreSchedule::sigma_p(const at::Tensor& t) const {
  return (o_.alpha_p * t).sqrt();
}
at::Tensor ScoreSchedule::eps(const at::Tensor& t) const {
  return (0.5 * o_.alpha_q * t).clamp(igso3::kMinEps, igso3::kMaxEps);
}
at::Tensor ScoreSchedule::sigma_r(const at::Tensor& t) const {
  return (2 * eps(t)).sqrt();
}
r3so3::Tangent ScoreSchedule::scores(const r3so3::Tangent& out, const at::Tensor& t) const {
  if (o_.target == ScoreTarget::Raw) return out;
  return {out.v / sigma_p(t).unsqueeze(-1), out.w / sigma_r(t).unsqueeze(-1)};
}
r3so3::Tangent ScoreSchedule::scores(const r3so3::Tangent& out, double t) const {
  if (o_.target == ScoreTarget::Raw) return out;
  return {out.v / sigma_p(t), out.w / sigma_r(t)};
}

at::Tensor score_times(int64_t N, const ScoreOptions& o, c10::optional<at::Generator> gen) {
  check(o.t_min > 0 && o.t_min < 1, "score_times", "needs 0 < t_min < 1");
  const auto u = at::rand({N}, gen, at::kFloat);
  switch (o.t_schedule) {
    case ScoreTimes::UniformSigma: {
      const double a = std::sqrt(o.t_min);
      return (a + (1 - a) * u).square().clamp(o.t_min, 1.0);  // float rounding past the ends
    }
    case ScoreTimes::LogUniform:
      // t_min^(1 − u) = exp((1 − u) ln t_min).
      return ((1 - u) * std::log(o.t_min)).exp().clamp(o.t_min, 1.0);
    case ScoreTimes::Uniform:
      break;
  }
  return o.t_min + (1 - o.t_min) * u;
}

ScoreSample score_perturb(const r3so3::Pose& x, const at::Tensor& t, const ScoreOptions& o,
                          c10::optional<at::Generator> gen) {
  const auto& p = x.p;
  const auto& R = x.R;
  check(t.dim() == 1 && t.size(0) == p.size(0), "score_perturb", "t must be [B]");
  const ScoreSchedule sched(o);
  ScoreSample s;
  s.t = t;
  s.sigma_p = sched.sigma_p(t);
  const auto eps = sched.eps(t);
  s.sigma_r = (2 * eps).sqrt();
  const auto z = at::randn(p.sizes(), gen, p.options());
  const auto dp = z * s.sigma_p.unsqueeze(1);
  s.score.v = -dp / (s.sigma_p * s.sigma_p).unsqueeze(1);
  const auto phi = igso3::sample(eps.to(at::kDouble), gen).to(p.dtype());  // body-frame noise
  if (o.coupling == Coupling::SE3) {
    s.x_t = r3so3::from_matrix(se3::rplus(se3::from_rt(R, p), at::cat({dp, phi}, 1)));
  } else {
    s.x_t.p = p + dp;
    s.x_t.R = so3::rplus(R, phi);
  }
  s.score.w = igso3::score(phi, eps.to(phi.dtype()));
  if (o.target == ScoreTarget::Raw) {
    s.target = s.score;
  } else {
    s.target.v = -z;  // σ_p s_p
    s.target.w = s.score.w * s.sigma_r.unsqueeze(1);
  }
  return s;
}

}  // namespace hgf::generative
