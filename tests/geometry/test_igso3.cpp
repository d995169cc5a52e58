// IGSO(3): normalisation by quadrature, the series (S) against its Poisson resummation (P),
// the Gaussian small-ε limit, the uniform large-ε limit, sampling by Kolmogorov–Smirnov, and
// the score against finite differences of log f along body perturbations.
#include "geometry/igso3.hpp"

#include "core/error.hpp"
#include "generative/paths.hpp"
#include "geometry/so3.hpp"
#include "support/errors.hpp"
#include "support/helpers.hpp"

namespace hgf::test {
namespace {

const auto f64 = at::TensorOptions().dtype(at::kDouble);

// Composite Simpson on [0, b] with n (even) intervals.
double simpson(const std::function<at::Tensor(const at::Tensor&)>& f, double b, int64_t n) {
  const auto x = at::linspace(0, b, n + 1, f64);
  const auto y = f(x);
  auto w = at::ones({n + 1}, f64);
  w.slice(0, 1, n, 2).fill_(4);
  w.slice(0, 2, n, 2).fill_(2);
  return ((w * y).sum() * (b / n / 3)).item<double>();
}

at::Tensor eps_t(double e) {
  return at::full({1}, e, f64);
}

class Igso3Eps : public ::testing::TestWithParam<double> {};

TEST_P(Igso3Eps, DensityIntegratesToOne) {
  const double e = GetParam();
  const double mass =
      simpson([&](const at::Tensor& w) { return igso3::angle_density(w, eps_t(e)); }, kPi, 200000);
  EXPECT_NEAR(mass, 1.0, 1e-8) << "ε = " << e;
}

TEST_P(Igso3Eps, SampledAnglesPassKolmogorovSmirnov) {
  const double e = GetParam();
  const int64_t n = 20000;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(2024);
  const auto w = std::get<0>(at::sort(igso3::sample_angle(at::full({n}, e, f64), gen)));
  // Reference CDF: Simpson-integrated density on a fine grid, independent of the sampler's
  // trapezoid tables, evaluated at each sample by linear interpolation.
  const int64_t G = 100000;
  const auto grid = at::linspace(0, kPi, G + 1, f64);
  const auto pdf = igso3::angle_density(grid, eps_t(e));
  const auto cdf =
      at::cat({at::zeros({1}, f64),
               at::cumsum((pdf.narrow(0, 0, G) + pdf.narrow(0, 1, G)) / 2, 0) * (kPi / G)});
  const auto k = at::clamp(at::searchsorted(grid, w), 1, G);
  const auto x0 = grid.index_select(0, k - 1), c0 = cdf.index_select(0, k - 1);
  const auto c1 = cdf.index_select(0, k);
  const auto F = c0 + (c1 - c0) * (w - x0) / (kPi / G);
  const auto hi = at::arange(1, n + 1, f64) / n, lo = at::arange(0, n, f64) / n;
  const double D = std::max(at::max(hi - F).item<double>(), at::max(F - lo).item<double>());
  EXPECT_LT(D, 1.628 / std::sqrt(static_cast<double>(n))) << "ε = " << e;  // 1% level
}

TEST_P(Igso3Eps, SamplerCheckAgreesWithTheDensity) {
  const double e = GetParam();
  const auto c = igso3::check_sampler(e, 20000, 11);
  EXPECT_LT(c.ks_statistic, c.ks_critical_1pct) << "ε = " << e;
  // Mean angle: Simpson over [0, π] here, the check's trapezoid up to its largest sample there.
  const double mean = simpson(
      [&](const at::Tensor& w) { return w * igso3::angle_density(w, eps_t(e)); }, kPi, 200000);
  EXPECT_NEAR(c.mean_angle_analytic, mean, 2e-3 * std::max(mean, 1e-2)) << "ε = " << e;
  EXPECT_NEAR(c.mean_angle_sampled, mean, 0.02 * mean) << "ε = " << e;
  EXPECT_THROW(igso3::check_sampler(e, 10, 1), Error);
}

TEST_P(Igso3Eps, ScoreMatchesFiniteDifferenceOfLogDensity) {
  const double e = GetParam();
  const double sigma = std::min(std::sqrt(2 * e), 2.5);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(77);
  for (double scale : {0.0, 0.01, 0.5, 1.0, 2.0}) {
    const double omega = std::min(scale * sigma, kPi - 0.05);
    auto axis = at::randn({3}, gen, f64);
    axis = axis / axis.norm();
    const auto phi = axis * omega;
    const auto R = so3::exp(phi);
    const double h = 1e-5 * std::max(sigma, 1e-2);
    const auto logf = [&](const at::Tensor& d) {
      const auto w = so3::log(at::matmul(R, so3::exp(d))).norm().reshape({1});
      return at::log(igso3::density(w, eps_t(e)));
    };
    const auto fd = fd_jacobian(logf, at::zeros({3}, f64), h).reshape({3});
    const auto s = igso3::score(phi, at::full({}, e, f64));
    const double scale_ref = std::max(1.0, fd.abs().max().item<double>());
    EXPECT_LE(max_abs_diff(s, fd), 1e-5 * scale_ref) << "ε = " << e << ", ω = " << omega;
    // The 1-D derivative agrees with a central difference too.
    if (omega > 1e-3) {
      const double hw = 1e-6;
      const auto wp = at::full({1}, omega + hw, f64), wm = at::full({1}, omega - hw, f64);
      const double fd1 =
          ((at::log(igso3::density(wp, eps_t(e))) - at::log(igso3::density(wm, eps_t(e)))) /
           (2 * hw))
              .item<double>();
      EXPECT_NEAR(igso3::dlog_density(at::full({1}, omega, f64), eps_t(e)).item<double>(), fd1,
                  1e-5 * std::max(1.0, std::abs(fd1)));
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Eps, Igso3Eps, ::testing::Values(1e-3, 0.1, 1.0, 5.0),
                         [](const auto& p_info) {
                           std::string s = std::to_string(p_info.param);
                           for (auto& c : s) c = (c == '.') ? '_' : c;
                           return "eps_" + s;
                         });

TEST(Igso3, SeriesAgreesWithPoissonResummation) {
  // Two independent derivations of the same function; both are accurate for ε in [0.05, 1].
  const auto w = at::linspace(0, kPi, 301, f64);
  for (double e : {0.05, 0.2, 0.5, 0.9, 1.5}) {
    const auto s = igso3::density_series(w, eps_t(e));
    const auto p = igso3::density_closed_form(w, eps_t(e), 6);
    EXPECT_LE(max_abs_diff(s, p), 1e-10 * s.abs().max().item<double>()) << "ε = " << e;
  }
}

TEST(Igso3, SmallEpsilonIsGaussianInTheRotationVector) {
  // For small ε the rotation vector is N(0, 2ε I): f/(8π²) → (4πε)^{-3/2} e^{-ω²/(4ε)}, and
  // the k = 0 term alone (images = 0) is that limit up to ω/(2 sin(ω/2)) e^{ε/4}.
  const double e = 1e-4;
  const auto w = at::linspace(0, 5 * std::sqrt(2 * e), 50, f64);
  const auto f = igso3::density(w, eps_t(e)) / (8 * kPi * kPi);
  const auto g = std::pow(4 * kPi * e, -1.5) * at::exp(-w * w / (4 * e));
  EXPECT_LT(((f - g).abs() / g).max().item<double>(), 1e-3);
  HGF_EXPECT_CLOSE(igso3::density_closed_form(w, eps_t(e), 0), igso3::density(w, eps_t(e)),
                   1e-9 * f.max().item<double>() * 8 * kPi * kPi);
  // Sample moments: mean 0, covariance 2ε I.
  auto gen = at::make_generator<at::CPUGeneratorImpl>(3);
  const int64_t n = 20000;
  const auto x = igso3::sample(at::full({n}, 1e-3, f64), gen);
  const auto cov = at::matmul(x.transpose(0, 1), x) / n;
  HGF_EXPECT_CLOSE(cov, 2e-3 * at::eye(3, f64), 2e-3 * 0.06);
  EXPECT_LT(x.mean(0).abs().max().item<double>(), 5 * std::sqrt(2e-3 / n));
}

TEST(Igso3, LargeEpsilonIsUniform) {
  // f = 1 + 3 e^{-2ε} χ_1(ω) + O(25 e^{-6ε}), χ_1 = 1 + 2 cos ω: uniform plus a vanishing l = 1
  // term.
  const auto w = at::linspace(0, kPi, 101, f64);
  const double e = 10.0;
  HGF_EXPECT_CLOSE(igso3::density(w, eps_t(e)), 1 + 3 * std::exp(-2 * e) * (1 + 2 * at::cos(w)),
                   30 * std::exp(-6 * e) + 1e-15);
  HGF_EXPECT_CLOSE(igso3::density(w, eps_t(50.0)), at::ones_like(w), 1e-15);
  // Score vanishes.
  auto gen = at::make_generator<at::CPUGeneratorImpl>(1);
  const auto phi = igso3::sample(at::full({100}, 10.0, f64), gen);
  EXPECT_LT(igso3::score(phi, at::full({100}, 10.0, f64)).abs().max().item<double>(), 1e-6);
}

TEST(Igso3, Float32IsSoundFrom1em4To10) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(6);
  const auto eps = at::logspace(-4, 1, 40, 10.0, at::TensorOptions().dtype(at::kFloat));
  const auto phi = igso3::sample(eps, gen);
  EXPECT_EQ(phi.scalar_type(), at::kFloat);
  EXPECT_TRUE(at::isfinite(phi).all().item<bool>());
  const auto s = igso3::score(phi, eps);
  EXPECT_TRUE(at::isfinite(s).all().item<bool>());
  const auto d = igso3::density(phi.norm(2, -1), eps);
  EXPECT_TRUE(at::isfinite(d).all().item<bool>());
  EXPECT_TRUE((d > 0).all().item<bool>());
  // float32 agrees with float64 to float32 precision.
  const auto s64 = igso3::score(phi.to(at::kDouble), eps.to(at::kDouble));
  EXPECT_LE(((s.to(at::kDouble) - s64).abs() / (s64.abs() + 1)).max().item<double>(), 1e-5);
}

TEST(Igso3, PerElementEpsilonSampling) {
  // A batch mixing two ε values samples each from its own law.
  auto gen = at::make_generator<at::CPUGeneratorImpl>(17);
  const int64_t n = 10000;
  const auto eps = at::cat({at::full({n}, 1e-3, f64), at::full({n}, 1.0, f64)});
  const auto w = igso3::sample_angle(eps, gen);
  const double m_small = w.narrow(0, 0, n).mean().item<double>();
  const double m_large = w.narrow(0, n, n).mean().item<double>();
  const auto mean_of = [](double e) {
    return simpson([&](const at::Tensor& x) { return x * igso3::angle_density(x, eps_t(e)); }, kPi,
                   100000);
  };
  EXPECT_NEAR(m_small, mean_of(1e-3), 0.01 * mean_of(1e-3));
  EXPECT_NEAR(m_large, mean_of(1.0), 0.02 * mean_of(1.0));
}

TEST(Igso3, RejectsOutOfRangeEpsilon) {
  EXPECT_THROW(igso3::density(at::zeros({2}, f64), at::full({2}, -1.0, f64)), Error);
  EXPECT_THROW(igso3::sample(at::full({2}, NAN, f64)), Error);
  EXPECT_THROW(igso3::score(at::zeros({2, 3}, f64), at::full({2}, 1e3, f64)), Error);
  // Just outside the range by more than float rounding: refused, the bounds printed as numbers.
  const auto e = test::error_of([] { igso3::sample(at::full({2}, 0.99e-5, f64)); });
  EXPECT_NE(e.find("[1e-05, 50], got values in [9.9e-06"), std::string::npos) << e;
}

// A float32 ε clamped to the range's ends is a rounding off them (float(1e-5) < 1e-5): the
// training path clamps that way (ScoreSchedule::eps), so it must sample and score, at the bound.
TEST(Igso3, Float32EpsilonAtTheBoundsIsAccepted) {
  const auto lo = at::full({64}, igso3::kMinEps, at::kFloat),
             hi = at::full({64}, igso3::kMaxEps, at::kFloat);
  ASSERT_LT(lo[0].item<double>(), igso3::kMinEps);  // the rounding this test is about
  const auto gen = at::detail::createCPUGenerator(4);
  const auto phi = igso3::sample(lo, gen);
  EXPECT_TRUE(at::isfinite(phi).all().item<bool>());
  // At ε = 1e-5 the angle is about √(2ε)·(√3-ish), far below 0.1 rad.
  EXPECT_LT(phi.norm(2, {1}).max().item<double>(), 0.1);
  EXPECT_TRUE(at::isfinite(igso3::score(phi, lo)).all().item<bool>());
  EXPECT_TRUE(at::isfinite(igso3::sample(hi, gen)).all().item<bool>());
  // And the whole training perturbation at times whose ε falls below the range.
  generative::ScoreOptions o;
  o.t_min = 1e-7;
  const auto x = r3so3::Pose{at::zeros({8, 3}), so3::random({8}, at::TensorOptions(), gen)};
  const auto s = generative::score_perturb(x, at::full({8}, 1e-7, at::kFloat), o, gen);
  EXPECT_TRUE(at::isfinite(s.target.w).all().item<bool>());
}

}  // namespace
}  // namespace hgf::test
