// The SE(3)-coupled paths (paper Eq. 4 and 5) and the paper's raw score target, checked against
// a second implementation of the group: the 4×4 matrix exponential of the twist (torch's
// matrix_exp), never against se3::exp/rplus, which the code uses.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "core/error.hpp"
#include "generative/paths.hpp"
#include "generative/solvers.hpp"
#include "geometry/so3.hpp"
#include "model/config.hpp"
#include "support/errors.hpp"

namespace hgf {
namespace {

using generative::Coupling;

// [ξ]^ = [[hat(φ), ρ], [0, 0]] for ξ = (ρ, φ) [B, 6].
torch::Tensor twist_matrix(const torch::Tensor& rho, const torch::Tensor& phi) {
  const int64_t B = rho.size(0);
  auto X = torch::zeros({B, 4, 4}, rho.options());
  const auto x = phi.select(1, 0), y = phi.select(1, 1), z = phi.select(1, 2);
  X.select(1, 0).select(1, 1).copy_(-z);
  X.select(1, 0).select(1, 2).copy_(y);
  X.select(1, 1).select(1, 0).copy_(z);
  X.select(1, 1).select(1, 2).copy_(-x);
  X.select(1, 2).select(1, 0).copy_(-y);
  X.select(1, 2).select(1, 1).copy_(x);
  X.slice(1, 0, 3).select(2, 3).copy_(rho);
  return X;
}

torch::Tensor matrix(const r3so3::Pose& g) {
  auto T = torch::zeros({g.p.size(0), 4, 4}, g.p.options());
  T.slice(1, 0, 3).slice(2, 0, 3).copy_(g.R);
  T.slice(1, 0, 3).select(2, 3).copy_(g.p);
  T.select(1, 3).select(1, 3).fill_(1);
  return T;
}

double max_abs(const torch::Tensor& a) {
  return a.abs().max().item<double>();
}

const auto kOpts = torch::TensorOptions().dtype(torch::kDouble);

TEST(Coupling, Se3FlowPathIsTheGroupGeodesicWithAConstantBodyTwist) {
  auto gen = at::detail::createCPUGenerator(11);
  const int64_t B = 32;
  const auto x0 = generative::sample_prior(B, {}, kOpts, gen);
  const r3so3::Pose x1{torch::randn({B, 3}, gen, kOpts), so3::random({B}, kOpts, gen)};
  const auto t = torch::rand({B}, gen, kOpts);
  const auto s = generative::flow_path(x0, x1, t, Coupling::SE3);
  const auto X = twist_matrix(s.velocity.v, s.velocity.w);
  // The twist leads from g0 to g1 in unit time, and g_t = g0 exp(t [ξ]^).
  EXPECT_LT(max_abs(torch::matmul(matrix(x0), torch::matrix_exp(X)) - matrix(x1)), 1e-8);
  const auto Tt = torch::matmul(matrix(x0), torch::matrix_exp(t.view({B, 1, 1}) * X));
  EXPECT_LT(max_abs(matrix(s.x_t) - Tt), 1e-8);
  // Unlike the decoupled path, the translation leaves the straight line.
  const auto d = generative::flow_path(x0, x1, t, Coupling::Decoupled);
  EXPECT_LT(max_abs(d.x_t.R - s.x_t.R), 1e-8);  // same rotation geodesic
  EXPECT_GT(max_abs(d.x_t.p - s.x_t.p), 1e-2);
}

TEST(Coupling, Se3ScorePerturbationIsTheGroupProductOfEq4) {
  auto gen = at::detail::createCPUGenerator(12);
  const int64_t B = 32;
  const auto p = torch::randn({B, 3}, gen, kOpts);
  const auto R = so3::random({B}, kOpts, gen);
  const auto t = torch::rand({B}, gen, kOpts) * 0.9 + 0.05;
  generative::ScoreOptions o;
  o.coupling = Coupling::SE3;
  const auto s = generative::score_perturb({p, R}, t, o, gen);
  // Recover the draws: Δp from the Gaussian score (s_p = -Δp / σ²), φ from the rotations. Not
  // circular: were the score in another frame (or the product missing J_l), the recovered Δp
  // would not rebuild x_t through the independent matrix exponential below.
  const auto sig2 = (o.alpha_p * t).unsqueeze(1);
  const auto dp = -s.score.v * sig2;
  const auto phi = so3::rminus(s.x_t.R, R);
  const auto expect = torch::matmul(matrix({p, R}), torch::matrix_exp(twist_matrix(dp, phi)));
  EXPECT_LT(max_abs(matrix(s.x_t) - expect), 1e-8);
  // Scaled targets (the default), as for the decoupled path.
  EXPECT_LT(max_abs(s.target.v - s.score.v * s.sigma_p.unsqueeze(1)), 1e-9);
  EXPECT_LT(max_abs(s.target.w - s.score.w * s.sigma_r.unsqueeze(1)), 1e-9);
  // The paper's raw target regresses the scores themselves.
  o.target = generative::ScoreTarget::Raw;
  const auto r = generative::score_perturb({p, R}, t, o, gen);
  EXPECT_TRUE(torch::equal(r.target.v, r.score.v));
  EXPECT_TRUE(torch::equal(r.target.w, r.score.w));
}

TEST(Coupling, ScheduleUnscalesOnlyScaledTargets) {
  generative::ScoreOptions o;
  o.alpha_p = 0.5;
  o.alpha_q = 1.5;
  const generative::ScoreSchedule sched(o);
  auto gen = at::detail::createCPUGenerator(13);
  const r3so3::Tangent out{torch::randn({4, 3}, gen, kOpts), torch::randn({4, 3}, gen, kOpts)};
  const double t = 0.3;
  const auto s = sched.scores(out, t);
  EXPECT_LT(max_abs(s.v - out.v / std::sqrt(0.5 * t)), 1e-12);
  EXPECT_LT(max_abs(s.w - out.w / std::sqrt(2 * (0.5 * 1.5 * t))), 1e-12);
  const auto st = sched.scores(out, torch::full({4}, t, kOpts));
  EXPECT_LT(max_abs(st.v - s.v), 1e-12);
  EXPECT_LT(max_abs(st.w - s.w), 1e-12);
  o.target = generative::ScoreTarget::Raw;
  const auto raw = generative::ScoreSchedule(o).scores(out, t);
  EXPECT_TRUE(torch::equal(raw.v, out.v));
  EXPECT_TRUE(torch::equal(raw.w, out.w));
}

TEST(Coupling, Se3EulerFollowsAConstantBodyTwistExactly) {
  auto gen = at::detail::createCPUGenerator(14);
  const int64_t B = 16;
  const auto x0 = generative::sample_prior(B, {}, kOpts, gen);
  const auto rho = torch::randn({B, 3}, gen, kOpts), phi = torch::randn({B, 3}, gen, kOpts);
  const auto field = [&](const r3so3::Pose&, double) { return r3so3::Tangent{rho, phi}; };
  generative::OdeOptions o;
  o.steps = 7;
  // A constant body twist is a one-parameter subgroup: Euler steps on the group are exact.
  const auto x = generative::integrate_flow(x0, field, o, nullptr, Coupling::SE3);
  const auto expect = torch::matmul(matrix(x0), torch::matrix_exp(twist_matrix(rho, phi)));
  EXPECT_LT(max_abs(matrix(x) - expect), 1e-8);
  const auto d = generative::integrate_flow(x0, field, o);  // decoupled: a different curve
  EXPECT_GT(max_abs(matrix(d) - expect), 1e-2);
  o.solver = generative::OdeSolver::RK4;
  const auto e =
      test::error_of([&] { generative::integrate_flow(x0, field, o, nullptr, Coupling::SE3); });
  EXPECT_NE(e.find("euler"), std::string::npos) << e;
}

TEST(Coupling, Se3ReverseStepIsTheGroupProductOfTheDrift) {
  auto gen = at::detail::createCPUGenerator(15);
  const int64_t B = 16;
  const r3so3::Pose x{torch::randn({B, 3}, gen, kOpts), so3::random({B}, kOpts, gen)};
  const auto sv = torch::randn({B, 3}, gen, kOpts), sw = torch::randn({B, 3}, gen, kOpts);
  generative::ScoreOptions o;
  o.coupling = Coupling::SE3;
  generative::SdeOptions so;
  so.steps = 1;
  so.probability_flow = true;  // deterministic: drift ½ g² s h per step
  const auto score = [&](const r3so3::Pose&, double) { return r3so3::Tangent{sv, sw}; };
  const auto y = generative::reverse_sde(x, score, o, so);
  const double h = 1 - o.t_min;
  const auto expect = torch::matmul(
      matrix(x),
      torch::matrix_exp(twist_matrix(0.5 * o.alpha_p * h * sv, 0.5 * o.alpha_q * h * sw)));
  EXPECT_LT(max_abs(matrix(y) - expect), 1e-8);
}

TEST(Coupling, ModelConfigCarriesTheSwitchesAndRefusesUnknownOnes) {
  const auto c = model::ModelConfig::from_json(
      {{"method", "diffusion"},
       {"score", {{"target", "raw"}, {"coupling", "se3"}, {"t_schedule", "uniform-sigma"}}},
       {"flow", {{"coupling", "se3"}}}},
      "cfg.json");
  EXPECT_EQ(c.score.target, generative::ScoreTarget::Raw);
  EXPECT_EQ(c.score.t_schedule, generative::ScoreTimes::UniformSigma);
  EXPECT_EQ(c.score.coupling, Coupling::SE3);
  EXPECT_EQ(c.flow.coupling, Coupling::SE3);
  const auto back = model::ModelConfig::from_json(c.to_json(), "round trip");
  EXPECT_EQ(back.to_json(), c.to_json());
  // Absent keys: the networks of every folder written before the switches (scaled, decoupled).
  const auto old = model::ModelConfig::from_json({{"score", {{"alpha_p", 1.0}}}}, "old.json");
  EXPECT_EQ(old.score.target, generative::ScoreTarget::Scaled);
  EXPECT_EQ(old.score.coupling, Coupling::Decoupled);
  EXPECT_EQ(old.score.t_schedule, generative::ScoreTimes::Uniform);
  EXPECT_EQ(old.flow.coupling, Coupling::Decoupled);
  auto e = test::error_of([] {
    model::ModelConfig::from_json({{"score", {{"coupling", "se(3)"}}}}, "cfg.json");
  });
  EXPECT_NE(e.find("cfg.json: field 'score.coupling'"), std::string::npos) << e;
  e = test::error_of([] {
    model::ModelConfig::from_json({{"score", {{"t_schedule", "logit-normal"}}}}, "cfg.json");
  });
  EXPECT_NE(e.find("cfg.json: field 'score.t_schedule'"), std::string::npos) << e;
  // Upper bounds, refused when the config is read rather than as a NaN loss later.
  for (const auto& bad : {nlohmann::json{{"score", {{"alpha_p", 1e300}}}},
                          nlohmann::json{{"score", {{"alpha_q", 101.0}}}},
                          nlohmann::json{{"prior", {{"sigma_p", 1e300}}}},
                          nlohmann::json{{"prior", {{"rot_eps", 51.0}}}},
                          nlohmann::json{{"prior", {{"rot_eps", 1e-6}}}}}) {
    e = test::error_of([&] { model::ModelConfig::from_json(bad, "cfg.json"); });
    const std::string field = bad.begin().key();  // "score" or "prior"
    EXPECT_NE(e.find("cfg.json: field '" + field + "'"), std::string::npos)
        << bad.dump() << ": " << e;
  }
  EXPECT_NO_THROW(model::ModelConfig::from_json(
      {{"score", {{"alpha_p", 100.0}, {"alpha_q", 100.0}}}, {"prior", {{"rot_eps", 50.0}}}},
      "cfg.json"));
  e = test::error_of([] {
    model::ModelConfig::from_json({{"flow", {{"couple", "se3"}}}}, "cfg.json");
  });
  EXPECT_NE(e.find("couple"), std::string::npos) << e;
}

}  // namespace
}  // namespace hgf
