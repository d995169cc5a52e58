// generative/paths: the two probability paths. The flow path against its endpoints and finite
// differences of the body velocity; the score targets against finite differences of the log
// densities (Gaussian and IGSO(3)).
#include "generative/paths.hpp"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <vector>

#include "core/error.hpp"
#include "geometry/igso3.hpp"
#include "geometry/so3.hpp"

namespace hgf {
namespace {

TEST(Paths, FlowPathHitsItsEndpointsWithTheBodyVelocityOmega) {
  const auto opts = torch::TensorOptions().dtype(torch::kDouble);
  auto gen = at::detail::createCPUGenerator(3);
  const int64_t B = 64;
  const auto x0 = generative::sample_prior(B, {}, opts, gen);
  const auto p1 = torch::randn({B, 3}, gen, opts);
  const auto R1 = so3::random({B}, opts, gen);
  const auto s0 = generative::flow_path(x0, {p1, R1}, torch::zeros({B}, opts));
  const auto s1 = generative::flow_path(x0, {p1, R1}, torch::ones({B}, opts));
  EXPECT_LT((s0.x_t.R - x0.R).abs().max().item<double>(), 1e-12);
  EXPECT_LT((s1.x_t.R - R1).abs().max().item<double>(), 1e-9);
  EXPECT_LT((s0.x_t.p - x0.p).abs().max().item<double>(), 1e-12);
  EXPECT_LT((s1.x_t.p - p1).abs().max().item<double>(), 1e-12);
  // Body velocity by central differences: Log(R_{t-h}ᵀ R_{t+h}) / 2h.
  const auto t = torch::rand({B}, gen, opts) * 0.8 + 0.1;
  const double h = 1e-6;
  const auto a = generative::flow_path(x0, {p1, R1}, t - h),
             b = generative::flow_path(x0, {p1, R1}, t + h);
  const auto w_fd = so3::rminus(b.x_t.R, a.x_t.R) / (2 * h);
  const auto s = generative::flow_path(x0, {p1, R1}, t);
  EXPECT_LT((w_fd - s.velocity.w).abs().max().item<double>(), 1e-6);
  EXPECT_LT(((b.x_t.p - a.x_t.p) / (2 * h) - s.velocity.v).abs().max().item<double>(), 1e-6);
}

TEST(Paths, ScoreTargetsAreFiniteDifferencesOfTheLogDensities) {
  const auto opts = torch::TensorOptions().dtype(torch::kDouble);
  auto gen = at::detail::createCPUGenerator(5);
  const int64_t B = 32;
  const auto p = torch::randn({B, 3}, gen, opts);
  const auto R = so3::random({B}, opts, gen);
  const auto t = torch::rand({B}, gen, opts) * 0.9 + 0.05;
  generative::ScoreOptions o;
  const auto s = generative::score_perturb({p, R}, t, o, gen);
  // Translation: log N(p_t; p, σ² I) differentiated numerically.
  const double h = 1e-6;
  const auto sig2 = (o.alpha_p * t).unsqueeze(1);
  auto logn = [&](const torch::Tensor& x) { return -(x - p).pow(2).sum(1, true) / (2 * sig2); };
  for (int k = 0; k < 3; ++k) {
    auto e = torch::zeros({B, 3}, opts);
    e.select(1, k).fill_(h);
    const auto fd = (logn(s.x_t.p + e) - logn(s.x_t.p - e)) / (2 * h);
    EXPECT_LT((fd.squeeze(1) - s.score.v.select(1, k)).abs().max().item<double>(), 1e-5);
  }
  // Rotation: d/dδ log f(Log(Rᵀ R_t Exp(δ)); ε) by central differences in the body frame.
  const auto eps = 0.5 * o.alpha_q * t;
  auto logf = [&](const torch::Tensor& Rt) {
    return igso3::density(so3::angle(so3::compose(so3::inverse(R), Rt)), eps).log();
  };
  for (int k = 0; k < 3; ++k) {
    auto d = torch::zeros({B, 3}, opts);
    d.select(1, k).fill_(1e-5);
    const auto fd = (logf(so3::rplus(s.x_t.R, d)) - logf(so3::rplus(s.x_t.R, -d))) / 2e-5;
    EXPECT_LT((fd - s.score.w.select(1, k)).abs().max().item<double>(),
              2e-3 * (1 + s.score.w.abs().max().item<double>()));
  }
  EXPECT_LT((s.target.v - s.score.v * s.sigma_p.unsqueeze(1)).abs().max().item<double>(), 1e-9);
  EXPECT_LT((s.target.w - s.score.w * (2 * eps).sqrt().unsqueeze(1)).abs().max().item<double>(),
            1e-9);
}

TEST(Paths, ScoreScheduleIsTheClosedFormClampedToTheIgso3Range) {
  generative::ScoreOptions o;
  o.alpha_p = 0.7;
  o.alpha_q = 3.0;
  const generative::ScoreSchedule s(o);
  for (const double t : {1e-7, 1e-3, 0.25, 1.0}) {
    const double eps = std::min(std::max(o.alpha_q * t / 2, 1e-5), 50.0);
    EXPECT_DOUBLE_EQ(s.sigma_p(t), std::sqrt(o.alpha_p * t));
    EXPECT_DOUBLE_EQ(s.eps(t), eps);
    EXPECT_DOUBLE_EQ(s.sigma_r(t), std::sqrt(2 * eps));
    // The tensor forms (training) agree with the scalar ones (sampling).
    const auto tt = torch::full({2}, t, torch::kDouble);
    EXPECT_DOUBLE_EQ(s.sigma_p(tt)[1].item<double>(), s.sigma_p(t));
    EXPECT_DOUBLE_EQ(s.eps(tt)[0].item<double>(), s.eps(t));
    EXPECT_DOUBLE_EQ(s.sigma_r(tt)[0].item<double>(), s.sigma_r(t));
  }
  o.alpha_q = 0;
  EXPECT_THROW(generative::ScoreSchedule{o}, Error);
}

// Each training-time schedule against its closed-form CDF on [t_min, 1] (Kolmogorov–Smirnov),
// and the paper's uniform draw bit for bit against the expression training used before the
// option (the committed runs' random streams).
TEST(Paths, ScoreTimesFollowTheirClosedFormDistributions) {
  using generative::ScoreTimes;
  generative::ScoreOptions o;
  o.t_min = 1e-3;
  const double a = std::sqrt(o.t_min), L = -std::log(o.t_min);
  const std::vector<std::pair<ScoreTimes, std::function<double(double)>>> cdfs = {
      {ScoreTimes::Uniform, [&](double t) { return (t - o.t_min) / (1 - o.t_min); }},
      {ScoreTimes::UniformSigma, [&](double t) { return (std::sqrt(t) - a) / (1 - a); }},
      {ScoreTimes::LogUniform, [&](double t) { return std::log(t / o.t_min) / L; }}};
  const int64_t N = 40000;
  std::vector<double> medians, means;
  for (const auto& [times, cdf] : cdfs) {
    o.t_schedule = times;
    auto gen = at::detail::createCPUGenerator(11);
    const auto t = generative::score_times(N, o, gen);
    ASSERT_EQ(t.dim(), 1);
    ASSERT_EQ(t.size(0), N);
    auto v = std::vector<double>(t.data_ptr<float>(), t.data_ptr<float>() + N);
    std::sort(v.begin(), v.end());
    EXPECT_GE(v.front(), o.t_min * (1 - 1e-6)) << generative::score_times_name(times);
    EXPECT_LE(v.back(), 1.0) << generative::score_times_name(times);
    double ks = 0;
    for (int64_t i = 0; i < N; ++i) {
      const double F = cdf(v[static_cast<size_t>(i)]);
      ks = std::max({ks, std::abs(F - static_cast<double>(i) / N),
                     std::abs(F - static_cast<double>(i + 1) / N)});
    }
    // The 1 % critical value is 1.63 / √N = 0.0082; a wrong power or base is off by > 0.1.
    EXPECT_LT(ks, 0.0082) << generative::score_times_name(times);
    medians.push_back(v[static_cast<size_t>(N / 2)]);
    means.push_back(t.to(torch::kDouble).mean().item<double>());
  }
  // The medians, in closed form: uniform (1 + t_min) / 2, uniform in σ ((a + 1) / 2)², log t_min
  // / 2.
  EXPECT_NEAR(medians[0], (1 + o.t_min) / 2, 0.01);
  EXPECT_NEAR(medians[1], std::pow((a + 1) / 2, 2), 0.01);
  EXPECT_NEAR(medians[2], std::sqrt(o.t_min), 0.003);
  o.t_schedule = ScoreTimes::Uniform;
  auto g1 = at::detail::createCPUGenerator(5), g2 = at::detail::createCPUGenerator(5);
  const auto before = o.t_min + (1 - o.t_min) * torch::rand({64}, g1);
  EXPECT_TRUE(torch::equal(generative::score_times(64, o, g2), before));
  o.t_min = 0;
  EXPECT_THROW(generative::score_times(4, o), Error);
}

}  // namespace
}  // namespace hgf
