// IGSO(3)(ε): the isotropic Gaussian on SO(3), i.e. the heat kernel, used by HOGraspDiff's
// rotational score matching (paper Eq. 2-4) and as an optional flow-matching prior.
//
// Density with respect to the normalised Haar measure, as a function of the rotation angle
// ω ∈ [0, π] (Nikolayev & Savyolova 1997; Leach et al. 2022):
//     f(ω; ε) = Σ_{l≥0} (2l+1) e^{-l(l+1)ε} sin((l+½)ω) / sin(ω/2).                 (S)
// The angle marginal is f(ω; ε) (1 - cos ω)/π; f ≡ 1 (uniform) as ε → ∞.
//
// Parameterisation: ε is half the time of a left-invariant Brownian motion on SO(3) driven by
// a standard Wiener process on so(3) ≅ R³ (dR = R dW, Cov W_t = t I): R_t ~ IGSO(3)(t/2).
// For small ε the rotation vector is ≈ N(0, 2ε I). The paper's ε_t = α_q t / 2 is therefore
// the Brownian time α_q t, the same law as its translation noise σ_t² = α_p t.
//
// Numerics: (S) converges fast for large ε but cancels catastrophically for small ε; there we
// use its exact Poisson resummation
//     f(ω; ε) = √π ε^{-3/2} e^{ε/4} / (2 sin(ω/2)) Σ_{k∈Z} (-1)^k (ω + 2πk) e^{-(ω+2πk)²/(4ε)}, (P)
// whose k = 0 term is the classic closed-form small-ε approximation; keeping |k| ≤ 3 makes it
// exact to double precision for ε < 1. All maths runs in float64 and returns the input dtype.
#pragma once

#include <ATen/core/Generator.h>
#include <ATen/core/Tensor.h>
#include <c10/util/Optional.h>

namespace hgf::igso3 {

// ε below which (P) is used and above which the adaptively truncated series (S).
inline constexpr double kClosedFormMaxEps = 1.0;
// Supported range of ε (float32 callers included).
inline constexpr double kMinEps = 1e-5;
inline constexpr double kMaxEps = 50.0;

// f(ω; ε); ω and ε broadcast. Chooses (P) or (S).
at::Tensor density(const at::Tensor& omega, const at::Tensor& eps);
// (S), truncated at the smallest L whose remaining terms are below `tol` (adaptive).
at::Tensor density_series(const at::Tensor& omega, const at::Tensor& eps, double tol = 1e-16);
// (P) with image terms |k| <= images (images = 0: the small-ε approximation alone).
at::Tensor density_closed_form(const at::Tensor& omega, const at::Tensor& eps, int images = 3);
// Angle marginal f(ω; ε) (1 - cos ω)/π on [0, π].
at::Tensor angle_density(const at::Tensor& omega, const at::Tensor& eps);
// d/dω log f(ω; ε).
at::Tensor dlog_density(const at::Tensor& omega, const at::Tensor& eps);

// Score: the left-trivialised gradient of log f at R = Exp(φ) with respect to a body-frame
// perturbation, d/dδ log f(R Exp(δ)) at δ = 0, as a 3-vector [..., 3]. Because f is a class
// function it equals (d log f/dω)(ω) φ/ω (also the left-perturbation gradient), → 0 at φ = 0.
// phi [..., 3], eps [...] (broadcast).
at::Tensor score(const at::Tensor& phi, const at::Tensor& eps);

// Angles ω ~ f(ω; ε)(1 - cos ω)/π for each ε [...]: inverse CDF, read from a table of 512
// log-spaced ε rows × 2049 quantiles built once per process (~0.3 s) and interpolated.
at::Tensor sample_angle(const at::Tensor& eps, c10::optional<at::Generator> gen = c10::nullopt);
// Rotation vectors [..., 3] of IGSO(3)(ε) samples: a uniform axis times sample_angle.
at::Tensor sample(const at::Tensor& eps, c10::optional<at::Generator> gen = c10::nullopt);

// The sampler against the density (what `hograspflow igso3` prints): n samples at ε, the
// one-sided Kolmogorov–Smirnov statistic of their angles against the trapezoid-integrated
// angle density (20 000 intervals up to the largest sample) and its 1 % critical value
// 1.628/√n, the sampled and analytic mean angles, and |score| at the median sample.
struct SamplerCheck {
  double eps = 0;
  int64_t samples = 0;
  uint64_t seed = 0;
  double mean_angle_sampled = 0, mean_angle_analytic = 0;
  double ks_statistic = 0, ks_critical_1pct = 0, score_at_median = 0;
};
// Throws unless 100 <= n <= 1e7.
SamplerCheck check_sampler(double eps, int64_t n, uint64_t seed);

}  // namespace hgf::igso3
