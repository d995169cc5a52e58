#include "geometry/igso3.hpp"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/error.hpp"
#include "geometry/detail.hpp"

namespace hgf::igso3 {

namespace {

constexpr double kPi = std::numbers::pi;

// Validates ε and returns it as float64. A float32 caller's ε clamped to a bound arrives a
// rounding off it (float(1e-5) = 9.99999975e-6): within 1e-6 relative of the range it is
// clamped onto it, not refused.
at::Tensor eps64(const at::Tensor& eps, const char* where) {
  check(eps.defined(), where, "ε is undefined");
  const auto e = eps.to(at::kDouble);
  if (e.numel() == 0) return e;
  const double lo = e.min().item<double>(), hi = e.max().item<double>();
  constexpr double kRounding = 1e-6;
  check(std::isfinite(lo) && std::isfinite(hi) && lo >= kMinEps * (1 - kRounding) &&
            hi <= kMaxEps * (1 + kRounding),
        where,
        "ε must be finite and in [" + format_number(kMinEps) + ", " + format_number(kMaxEps) +
            "], got values in [" + format_number(lo) + ", " + format_number(hi) + "]");
  return lo < kMinEps || hi > kMaxEps ? e.clamp(kMinEps, kMaxEps) : e;
}

at::Tensor omega64(const at::Tensor& omega, const char* where) {
  check(omega.defined(), where, "ω is undefined");
  return omega.to(at::kDouble);
}

at::ScalarType out_type(const at::Tensor& a) {
  return a.scalar_type() == at::kFloat ? at::kFloat : at::kDouble;
}

// ------------------------------------------------------------------------------------------
// Closed form (P). Factoring e^{-ω²/(4ε)} out of the image sum keeps every exponent <= 0 for
// ω ∈ [0, π]:  f = √π ε^{-3/2} e^{ε/4} e^{-ω²/(4ε)} (1 + ρ(ω)) / sinc(ω/2),
//   ρ = Σ_{k=1..K} (-1)^k [E_k + E_-k - 2πk (E_-k - E_k)/ω],
//   E_k = exp(-πk(ω + πk)/ε), E_-k = exp(-πk(πk - ω)/ε).
// ρ is even in ω; its (E_-k - E_k)/ω part is evaluated through sinh(x)/x near ω = 0.
struct Images {
  at::Tensor rho;   // ρ(ω)
  at::Tensor drho;  // ρ'(ω)
};

Images images(const at::Tensor& w, const at::Tensor& e, int K) {
  auto rho = at::zeros_like(w), drho = at::zeros_like(w);
  const auto w_safe = at::clamp_min(w, 1e-300);
  for (int k = 1; k <= K; ++k) {
    const double pk = kPi * k;
    const auto a = pk / e;                   // πk/ε
    const auto c = at::exp(-pk * pk / e);    // e^{-π²k²/ε}
    const auto Ep = at::exp(-a * (w + pk));  // E_k
    const auto Em = at::exp(-a * (pk - w));  // E_-k
    const auto x = a * w;
    const auto small = x < 1e-3;
    // (E_-k - E_k)/ω = 2 c a sinh(x)/x, and its derivative 2 c a² (x cosh x - sinh x)/x².
    const auto diff_w = at::where(small, 2 * c * a * (1 + x * x / 6), (Em - Ep) / w_safe);
    const auto ddiff_w = at::where(small, 2 * c * a * a * x / 3,
                                   (a * (Em + Ep)) / w_safe - (Em - Ep) / (w_safe * w_safe));
    const double sign = (k % 2 == 0) ? 1.0 : -1.0;
    rho = rho + sign * (Ep + Em - 2 * pk * diff_w);
    drho = drho + sign * (a * (Em - Ep) - 2 * pk * ddiff_w);
  }
  return {rho, drho};
}

at::Tensor prefactor(const at::Tensor& e) {  // √π ε^{-3/2} e^{ε/4}
  return std::sqrt(kPi) * at::pow(e, -1.5) * at::exp(e / 4);
}

// sin(ω/2)/(ω/2) (at::sinc is the normalised sin(πx)/(πx)).
at::Tensor sinc_half(const at::Tensor& w) {
  return at::sinc(w / (2 * kPi));
}

// ------------------------------------------------------------------------------------------
// Series (S) rewritten without the 1/sin(ω/2): χ_l(ω) = 1 + 2 Σ_{m=1..l} cos(mω), hence
//   f = Σ_m b_m cos(mω),  b_0 = Σ_l c_l,  b_m = 2 Σ_{l>=m} c_l,  c_l = (2l+1) e^{-l(l+1)ε},
// which is finite at ω = 0 and ω = π and differentiates term by term.
int64_t series_terms(double eps_min, double tol) {
  // |χ_l| <= 2l+1, so term l is bounded by t_l = (2l+1)² e^{-l(l+1)ε}. Once the terms shrink
  // by at least half per step, the tail after L is below 2 t_L.
  for (int64_t l = 1; l < 200000; ++l) {
    const double t = (2.0 * l + 1) * (2.0 * l + 1) * std::exp(-l * (l + 1.0) * eps_min);
    const double ratio =
        std::pow((2.0 * l + 3) / (2.0 * l + 1), 2) * std::exp(-2.0 * (l + 1) * eps_min);
    if (2 * t < tol && ratio < 0.5) return l;
  }
  throw Error("igso3::density_series: series does not converge for ε = " + std::to_string(eps_min));
}

// b_m for m = 0..L, [N, L+1].
at::Tensor series_coeffs(const at::Tensor& e_flat, int64_t L) {
  const auto l = at::arange(L + 1, e_flat.options());
  const auto c = (2 * l + 1) * at::exp(-l * (l + 1) * e_flat.unsqueeze(-1));
  auto b = at::flip(at::cumsum(at::flip(c, {-1}), -1), {-1});
  auto scale = at::full({L + 1}, 2.0, e_flat.options());
  scale.index_put_({0}, 1.0);
  return b * scale;
}

// Broadcasts ω and ε and flattens both to [N].
std::pair<at::Tensor, at::Tensor> flat_pair(const at::Tensor& w, const at::Tensor& e,
                                            std::vector<int64_t>& shape) {
  auto b = at::broadcast_tensors({w, e});
  shape = b[0].sizes().vec();
  return {b[0].reshape({-1}), b[1].reshape({-1})};
}

enum class SeriesOut { Density, DlogOverOmega };

at::Tensor series_eval(const at::Tensor& w, const at::Tensor& e, double tol, SeriesOut what) {
  if (w.numel() == 0) return at::empty_like(w);
  const int64_t L = series_terms(e.min().item<double>(), tol);
  const auto b = series_coeffs(e, L);
  const auto m = at::arange(L + 1, w.options());
  const auto mw = m * w.unsqueeze(-1);  // [N, L+1]
  const auto f = (b * at::cos(mw)).sum(-1);
  if (what == SeriesOut::Density) return f;
  // f'(ω)/ω = -Σ m² b_m sinc(mω), finite at ω = 0.
  const auto fp_over_w = -(m * m * b * at::sinc(mw / kPi)).sum(-1);
  return fp_over_w / f;
}

// d log f / dω divided by ω, [N] float64; finite at ω = 0. Used by dlog_density and score.
at::Tensor dlog_over_omega(const at::Tensor& w, const at::Tensor& e) {
  auto out = at::empty_like(w);
  const auto closed = e < kClosedFormMaxEps;
  const auto ic = at::nonzero(closed).squeeze(-1), is = at::nonzero(~closed).squeeze(-1);
  if (ic.numel() > 0) {
    const auto wc = w.index_select(0, ic), ec = e.index_select(0, ic);
    // dlog f = -ω/(2ε) + ω D(ω) + ρ'/(1+ρ), D = 1/ω² - cot(ω/2)/(2ω). ρ'/ω is even and
    // smooth; below ω = 1e-4 its value there is used (error O(1e-8) of an image term).
    const auto wl = at::clamp_min(wc, 1e-4);
    const auto im = images(wl, ec, 3);
    const auto r =
        -1 / (2 * ec) + geometry_detail::coef_ljac_inv(wc * wc) + im.drho / (wl * (1 + im.rho));
    out.index_copy_(0, ic, r);
  }
  if (is.numel() > 0) {
    out.index_copy_(
        0, is,
        series_eval(w.index_select(0, is), e.index_select(0, is), 1e-16, SeriesOut::DlogOverOmega));
  }
  return out;
}

}  // namespace

at::Tensor density_closed_form(const at::Tensor& omega, const at::Tensor& eps, int images_k) {
  const auto e = eps64(eps, "igso3::density_closed_form");
  const auto w = omega64(omega, "igso3::density_closed_form");
  check(images_k >= 0 && images_k <= 50, "igso3::density_closed_form",
        "images must be in [0, 50], got " + std::to_string(images_k));
  const auto bt = at::broadcast_tensors({w, e});
  const auto &wb = bt[0], &eb = bt[1];
  const auto im = images(wb, eb, images_k);
  const auto f = prefactor(eb) * at::exp(-wb * wb / (4 * eb)) * (1 + im.rho) / sinc_half(wb);
  return f.to(out_type(omega));
}

at::Tensor density_series(const at::Tensor& omega, const at::Tensor& eps, double tol) {
  const auto e = eps64(eps, "igso3::density_series");
  const auto w = omega64(omega, "igso3::density_series");
  std::vector<int64_t> shape;
  auto [wf, ef] = flat_pair(w, e, shape);
  return series_eval(wf, ef, tol, SeriesOut::Density).view(shape).to(out_type(omega));
}

at::Tensor density(const at::Tensor& omega, const at::Tensor& eps) {
  const auto e = eps64(eps, "igso3::density");
  const auto w = omega64(omega, "igso3::density");
  std::vector<int64_t> shape;
  auto [wf, ef] = flat_pair(w, e, shape);
  auto out = at::empty_like(wf);
  const auto closed = ef < kClosedFormMaxEps;
  const auto ic = at::nonzero(closed).squeeze(-1), is = at::nonzero(~closed).squeeze(-1);
  if (ic.numel() > 0) {
    out.index_copy_(0, ic, density_closed_form(wf.index_select(0, ic), ef.index_select(0, ic)));
  }
  if (is.numel() > 0) {
    out.index_copy_(
        0, is,
        series_eval(wf.index_select(0, is), ef.index_select(0, is), 1e-16, SeriesOut::Density));
  }
  return out.view(shape).to(out_type(omega));
}

at::Tensor angle_density(const at::Tensor& omega, const at::Tensor& eps) {
  const auto w = omega64(omega, "igso3::angle_density");
  return (density(w, eps) * (1 - at::cos(w)) / kPi).to(out_type(omega));
}

at::Tensor dlog_density(const at::Tensor& omega, const at::Tensor& eps) {
  const auto e = eps64(eps, "igso3::dlog_density");
  const auto w = omega64(omega, "igso3::dlog_density");
  std::vector<int64_t> shape;
  auto [wf, ef] = flat_pair(w, e, shape);
  return (dlog_over_omega(wf, ef) * wf).view(shape).to(out_type(omega));
}

at::Tensor score(const at::Tensor& phi, const at::Tensor& eps) {
  geometry_detail::check_tensor(phi, {3}, "igso3::score");
  const auto e = eps64(eps, "igso3::score");
  const auto p = phi.to(at::kDouble);
  const auto w = p.norm(2, -1);
  std::vector<int64_t> shape;
  auto [wf, ef] = flat_pair(w, e, shape);
  const auto r = dlog_over_omega(wf, ef).view(shape).unsqueeze(-1);
  return (r * p).to(phi.scalar_type());
}

namespace {

// ω_max(ε): the sampler's support. Beyond 10 standard deviations of the small-ε Gaussian the
// angle mass is < 1e-20; for large ε it is the whole [0, π].
at::Tensor support(const at::Tensor& e) {
  return at::clamp_max(10 * at::sqrt(2 * e), kPi);
}

// Inverse-CDF table of the angle law on a log-spaced grid of ε, built once per process on
// first use and immutable afterwards. Rows hold the quantiles at Q+1 uniform levels divided
// by ω_max(ε): for small ε that ratio barely depends on ε, so linear interpolation between
// neighbouring rows (Δ ln ε ≈ 0.03) is accurate to ~1e-6 in ω.
struct QuantileTable {
  static constexpr int64_t kRows = 512, kQ = 2048, kG = 4096;
  double log_lo = std::log(kMinEps), log_hi = std::log(kMaxEps);
  at::Tensor table;  // [kRows * (kQ + 1)], float64

  QuantileTable() {
    const auto opts = at::TensorOptions().dtype(at::kDouble);
    const auto levels = at::linspace(0, 1, kQ + 1, opts);
    const auto eps_rows =
        at::clamp(at::exp(at::linspace(log_lo, log_hi, kRows, opts)), kMinEps, kMaxEps);
    std::vector<at::Tensor> rows;
    for (int64_t r0 = 0; r0 < kRows; r0 += 64) {
      const auto eu = eps_rows.narrow(0, r0, std::min<int64_t>(64, kRows - r0));
      const auto wmax = support(eu).unsqueeze(-1);                // [u, 1]
      const auto grid = wmax * at::linspace(0, 1, kG + 1, opts);  // [u, G+1]
      const auto pdf = angle_density(grid, eu.unsqueeze(-1));
      const auto dw = wmax / kG;
      // Trapezoid CDF, normalised (which also absorbs the quadrature error).
      auto cdf = at::cat({at::zeros_like(wmax),
                          at::cumsum((pdf.narrow(-1, 0, kG) + pdf.narrow(-1, 1, kG)) * dw / 2, -1)},
                         -1);
      cdf = cdf / cdf.narrow(-1, kG, 1);
      const auto lv = levels.expand({eu.numel(), kQ + 1}).contiguous();
      const auto k = at::clamp(at::searchsorted(cdf, lv), 1, kG);  // first index with cdf >= v
      const auto c0 = cdf.gather(-1, k - 1), c1 = cdf.gather(-1, k);
      const auto span = c1 - c0;
      const auto frac =
          at::where(span > 0, (lv - c0) / at::where(span > 0, span, at::ones_like(span)),
                    at::zeros_like(span));
      rows.push_back((k - 1).to(at::kDouble) / kG + frac / kG);  // quantile / ω_max
    }
    table = at::cat(rows, 0).reshape({-1});
  }
};

const QuantileTable& quantile_table() {
  static const QuantileTable t;  // thread-safe initialisation, read-only afterwards
  return t;
}

}  // namespace

at::Tensor sample_angle(const at::Tensor& eps, c10::optional<at::Generator> gen) {
  const auto e = eps64(eps, "igso3::sample_angle").reshape({-1});
  const int64_t N = e.numel();
  if (N == 0) return at::empty_like(eps);
  const auto& qt = quantile_table();
  constexpr int64_t R = QuantileTable::kRows, Q = QuantileTable::kQ;
  // Bilinear lookup: row position from ln ε, column position from u ~ U[0, 1).
  const auto x = (at::log(e) - qt.log_lo) / (qt.log_hi - qt.log_lo) * (R - 1);
  const auto i = at::clamp(at::floor(x), 0, R - 2).to(at::kLong);
  const auto a = x - i.to(at::kDouble);
  const auto u = at::rand({N}, gen, e.options()) * Q;
  const auto j = at::clamp_max(at::floor(u), Q - 1).to(at::kLong);
  const auto b = u - j.to(at::kDouble);
  const auto at_ij = [&](const at::Tensor& ii, const at::Tensor& jj) {
    return qt.table.index_select(0, ii * (Q + 1) + jj);
  };
  const auto lo = at_ij(i, j) * (1 - b) + at_ij(i, j + 1) * b;
  const auto hi = at_ij(i + 1, j) * (1 - b) + at_ij(i + 1, j + 1) * b;
  const auto w = ((1 - a) * lo + a * hi) * support(e);
  return w.view(eps.sizes()).to(out_type(eps));
}

at::Tensor sample(const at::Tensor& eps, c10::optional<at::Generator> gen) {
  const auto w = sample_angle(eps, gen).to(at::kDouble);
  auto shape = eps.sizes().vec();
  shape.push_back(3);
  auto axis = at::randn(shape, gen, at::TensorOptions().dtype(at::kDouble));
  axis = axis / axis.norm(2, -1, true);
  return (axis * w.unsqueeze(-1)).to(out_type(eps));
}

SamplerCheck check_sampler(double eps, int64_t n, uint64_t seed) {
  check(n >= 100 && n <= 10'000'000, "igso3 --samples",
        "expected 100..1e7, got " + std::to_string(n));
  auto gen = at::make_generator<at::CPUGeneratorImpl>(seed);
  const auto e = at::full({n}, eps, at::kDouble);
  const auto phi = sample(e, gen);
  const auto w = std::get<0>(at::sort(phi.norm(2, -1)));
  // Analytic CDF at the sorted samples by trapezoid quadrature of the angle density.
  const int64_t G = 20000;
  const double wmax = w[-1].item<double>();
  const auto grid = at::linspace(0, wmax, G + 1, at::kDouble);
  const auto pdf = angle_density(grid, at::full({1}, eps, at::kDouble));
  const auto cdf =
      at::cat({at::zeros({1}, at::kDouble),
               at::cumsum((pdf.narrow(0, 0, G) + pdf.narrow(0, 1, G)) / 2, 0) * (wmax / G)});
  const auto idx = at::clamp(at::searchsorted(grid, w), 0, G);
  const auto F = cdf.index_select(0, idx);
  const auto emp_hi = at::arange(1, n + 1, at::kDouble) / static_cast<double>(n);
  SamplerCheck r;
  r.eps = eps;
  r.samples = n;
  r.seed = seed;
  r.ks_statistic = at::max(at::abs(emp_hi - F)).item<double>();
  r.ks_critical_1pct = 1.628 / std::sqrt(static_cast<double>(n));
  r.mean_angle_sampled = w.mean().item<double>();
  r.mean_angle_analytic = ((grid * pdf).narrow(0, 0, G).sum() * (wmax / G)).item<double>();
  r.score_at_median = score(phi.narrow(0, n / 2, 1), e.narrow(0, 0, 1)).norm().item<double>();
  return r;
}

}  // namespace hgf::igso3
