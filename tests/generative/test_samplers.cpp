// Solvers and guidance against closed forms: constant body velocities, an ODE whose solution is
// known, convergence orders, the exact marginal field of a Gaussian -> mixture flow, the exact
// score of a point mass under the VE diffusion, finite differences of the guidance gradient, and
// classifier-free guidance against direct network calls.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "core/error.hpp"
#include "eval/emd.hpp"
#include "generative/grasp_sampler.hpp"
#include "geometry/igso3.hpp"
#include "geometry/se3.hpp"
#include "geometry/so3.hpp"
#include "support/helpers.hpp"

namespace hgf {
namespace {

using generative::FieldValue;
using generative::OdeOptions;
using generative::OdeSolver;
using generative::PoseBatch;

at::Generator gen(uint64_t s) {
  return at::detail::createCPUGenerator(s);
}
const auto kF64 = at::TensorOptions().dtype(at::kDouble);

PoseBatch random_state(int64_t N, uint64_t seed) {
  auto g = gen(seed);
  return {at::randn({N, 3}, g, kF64), so3::random({N}, kF64, g)};
}

eval::PoseSet to_set(const at::Tensor& p, const at::Tensor& R) {
  const auto T = se3::from_rt(R, p).contiguous();
  eval::PoseSet out(static_cast<size_t>(T.size(0)));
  for (size_t k = 0; k < out.size(); ++k)
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) out[k](r, c) = T[static_cast<int64_t>(k)][r][c].item<double>();
  return out;
}

TEST(Samplers, ConstantBodyVelocityIntegratesToExp) {
  for (auto solver : {OdeSolver::Euler, OdeSolver::RK4})
    for (auto st : {test::State::Identity, test::State::NearIdentity, test::State::Random}) {
      const auto x0 = random_state(16, 3);
      const auto w = test::rotvecs(st, at::kDouble, 16);
      const auto v = at::randn({16, 3}, gen(4), kF64);
      const generative::Field f = [&](const at::Tensor&, const at::Tensor&, double) {
        return FieldValue{v, w};
      };
      OdeOptions o;
      o.solver = solver;
      o.steps = 7;
      const auto x1 = generative::integrate_flow(x0, f, o);
      EXPECT_LT(test::max_abs_diff(x1.R, at::matmul(x0.R, so3::exp(w))), 1e-12)
          << generative::ode_solver_name(solver) << " " << test::state_name(st);
      EXPECT_LT(test::max_abs_diff(x1.p, x0.p + v), 1e-12);
    }
}

// dR/dt = R [Log(Rᵀ R*)]x, dp/dt = p* - p has the solution R(t) = R0 Exp((1 - e^{-t}) φ),
// φ = Log(R0ᵀ R*), and p(t) = p* + (p0 - p*) e^{-t}.
TEST(Samplers, Rk4MatchesClosedFormAndBeatsEuler) {
  const auto x0 = random_state(32, 5);
  const auto target = random_state(32, 6);
  // Keep φ away from π, where Log is discontinuous.
  const auto phi = so3::rminus(target.R, x0.R) * 0.9;
  const auto Rstar = so3::rplus(x0.R, phi);
  const generative::Field f = [&](const at::Tensor& p, const at::Tensor& R, double) {
    return FieldValue{target.p - p, so3::rminus(Rstar, R)};
  };
  const double s = 1 - std::exp(-1.0);
  const auto R_exact = so3::rplus(x0.R, s * phi);
  const auto p_exact = target.p + (x0.p - target.p) * std::exp(-1.0);
  auto err = [&](OdeSolver solver, int64_t steps) {
    OdeOptions o;
    o.solver = solver;
    o.steps = steps;
    const auto x = generative::integrate_flow(x0, f, o);
    return std::max(so3::distance(x.R, R_exact).max().item<double>(),
                    test::max_abs_diff(x.p, p_exact));
  };
  EXPECT_LT(err(OdeSolver::RK4, 10), 1e-5);
  EXPECT_GT(err(OdeSolver::Euler, 10), 1e-3);
  EXPECT_LT(err(OdeSolver::RK4, 10), err(OdeSolver::Euler, 10) / 100);
}

// A time-varying, non-commuting body velocity: the Munthe-Kaas dexp⁻¹ correction matters, and
// RK4's error falls ~16x per halving of the step (reference: a 256-step RK4 solution, itself
// checked against 20000 Euler steps).
TEST(Samplers, Rk4IsFourthOrderOnNonCommutingField) {
  const auto x0 = random_state(8, 9);
  const auto a = at::randn({8, 3}, gen(10), kF64), b = at::randn({8, 3}, gen(11), kF64) * 2;
  const generative::Field f = [&](const at::Tensor& p, const at::Tensor&, double t) {
    return FieldValue{at::sin(p) * t, a + t * b + (t * t) * at::cross(a, b, 1)};
  };
  auto run = [&](OdeSolver solver, int64_t steps) {
    OdeOptions o;
    o.solver = solver;
    o.steps = steps;
    return generative::integrate_flow(x0, f, o);
  };
  const auto ref = run(OdeSolver::RK4, 256);
  const auto euler_ref = run(OdeSolver::Euler, 20000);
  EXPECT_LT(so3::distance(ref.R, euler_ref.R).max().item<double>(), 1e-3);
  auto err = [&](int64_t n) {
    const auto x = run(OdeSolver::RK4, n);
    return so3::distance(x.R, ref.R).max().item<double>();
  };
  const double e8 = err(8), e16 = err(16);
  EXPECT_GT(e8 / e16, 10.0) << e8 << " " << e16;  // 4th order: ~16
  const auto eu = run(OdeSolver::Euler, 16);
  EXPECT_LT(e16, so3::distance(eu.R, ref.R).max().item<double>() / 50);
}

TEST(Samplers, TimeGridValidation) {
  OdeOptions o;
  o.grid = {0.0, 0.5, 0.4, 1.0};
  EXPECT_THROW(generative::ode_time_grid(o), Error);
  o.grid = {0.1, 1.0};
  EXPECT_THROW(generative::ode_time_grid(o), Error);
  o.grid = {0.0, 0.2, 1.0};
  EXPECT_EQ(generative::ode_time_grid(o).size(), 3u);
  o.grid.clear();
  o.steps = 0;
  EXPECT_THROW(generative::ode_time_grid(o), Error);
  EXPECT_THROW(generative::parse_ode_solver("midpoint"), Error);
}

// The exact marginal velocity of the linear path from N(0, I) to a K-point mixture:
// u(x, t) = (E[x1 | x_t = x] - x) / (1 - t), weights ∝ N(x; t x_k, (1 - t)² I); and, for the
// rotation, the geodesic field to one target R*: ω = Log(Rᵀ R*) / (1 - t).
TEST(Samplers, ClosedFormFieldRecoversMixture) {
  const auto centers =
      at::tensor({0.3, 0.0, 0.0, -0.2, 0.25, 0.0, 0.0, -0.1, 0.3}, kF64).reshape({3, 3});
  const auto Rstar = so3::exp(at::tensor({0.4, -0.8, 0.3}, kF64)).unsqueeze(0);
  const generative::Field f = [&](const at::Tensor& p, const at::Tensor& R, double t) {
    const double s = std::max(1 - t, 1e-4);
    const auto d = p.unsqueeze(1) - t * centers.unsqueeze(0);        // [N, K, 3]
    const auto w = at::softmax(-d.pow(2).sum(-1) / (2 * s * s), 1);  // [N, K]
    const auto mean = at::matmul(w, centers);
    return FieldValue{(mean - p) / s, so3::rminus(Rstar.expand_as(R), R) / s};
  };
  const int64_t N = 300;
  auto g = gen(21);
  const PoseBatch x0{at::randn({N, 3}, g, kF64), so3::random({N}, kF64, g)};
  OdeOptions o;
  o.solver = OdeSolver::RK4;
  o.steps = 60;
  const auto x = generative::integrate_flow(x0, f, o);
  const auto target = to_set(centers, Rstar.expand({3, 3, 3}));
  const double e = eval::emd(to_set(x.p, x.R), target).emd;
  const double e0 = eval::emd(to_set(x0.p, x0.R), target).emd;
  EXPECT_LT(e, 0.05) << "prior EMD " << e0;
  EXPECT_GT(e0, 1.0);
}

// Point mass at (p*, R*): under the trained forward process (σ_p² = α_p t, ε = α_q t / 2) the
// t-marginal is N(p*, α_p t) × IGSO(3)(R*, ε_t) with closed-form scores; the reverse SDE from
// t = 1 must end at t_min with exactly that spread (std √(α_p t_min) per axis).
TEST(Samplers, ReverseSdeRecoversPointMassWithTheRightSpread) {
  generative::ScoreOptions sched;
  sched.alpha_p = 1.0;
  sched.alpha_q = 2.0;
  sched.t_min = 0.01;
  const auto pstar = at::tensor({0.2, -0.1, 0.3}, kF64);
  const auto Rstar = so3::exp(at::tensor({-0.5, 0.2, 0.9}, kF64));
  const generative::Field score = [&](const at::Tensor& p, const at::Tensor& R, double t) {
    const auto eps = at::full({p.size(0)}, 0.5 * sched.alpha_q * t, kF64);
    const auto phi = so3::rminus(R, Rstar.expand_as(R));  // R = R* Exp(φ)
    return FieldValue{-(p - pstar) / (sched.alpha_p * t), igso3::score(phi, eps)};
  };
  for (bool pf : {false, true}) {
    generative::SdeOptions o;
    o.steps = 400;
    o.probability_flow = pf;
    const int64_t N = 2000;
    auto xT = generative::sde_prior(N, sched, kF64, gen(31));
    // The SDE forgets a mismatched start (its deviation shrinks ∝ t); the probability-flow ODE
    // only ∝ √t, so it starts from the exact t = 1 marginal N(p*, α_p) instead.
    if (pf) xT.p = pstar + at::randn({N, 3}, gen(33), kF64) * std::sqrt(sched.alpha_p);
    const auto x = generative::reverse_sde(xT, score, sched, o, gen(32));
    const double expected = std::sqrt(sched.alpha_p * sched.t_min);  // 0.1
    const auto dp = x.p - pstar;
    EXPECT_LT(dp.mean(0).abs().max().item<double>(), 0.02) << "pf " << pf;
    const double sd = dp.std(0).mean().item<double>();
    EXPECT_NEAR(sd, expected, 0.2 * expected) << "pf " << pf;
    // Rotation spread: per-axis std of Log(R*ᵀ R) ≈ √(2 ε_min) = √(α_q t_min).
    const auto phi = so3::rminus(x.R, Rstar.expand_as(x.R));
    const double sr = phi.std(0).mean().item<double>();
    const double er = std::sqrt(sched.alpha_q * sched.t_min);
    EXPECT_NEAR(sr, er, 0.25 * er) << "pf " << pf;
  }
}

TEST(Guidance, GradientMatchesFiniteDifferences) {
  generative::ApproachGuidance g;
  for (auto st : {test::State::Identity, test::State::NearIdentity, test::State::Random}) {
    const auto R = so3::exp(test::rotvecs(st, at::kDouble, 16));
    const auto grad = generative::approach_gradient(R, g);
    const double h = 1e-6;
    for (int i = 0; i < 3; ++i) {
      auto e = at::zeros({16, 3}, kF64);
      e.select(1, i).fill_(h);
      const auto fd = (generative::approach_alignment(so3::rplus(R, e), g) -
                       generative::approach_alignment(so3::rplus(R, -e), g)) /
                      (2 * h);
      EXPECT_LT(test::max_abs_diff(fd, grad.select(1, i)), 1e-8) << test::state_name(st);
    }
  }
}

TEST(Guidance, IncreasesAlignmentOnlyBelowThreshold) {
  generative::ApproachGuidance g;
  g.weight = 2.0;
  const auto x0 = random_state(256, 41);
  const auto c0 = generative::approach_alignment(x0.R, g);
  const generative::Field f = [&](const at::Tensor& p, const at::Tensor& R, double) {
    return FieldValue{at::zeros_like(p),
                      generative::apply_approach_guidance(at::zeros_like(p), R, g)};
  };
  OdeOptions o;
  o.steps = 20;
  const auto x = generative::integrate_flow(x0, f, o);
  const auto c1 = generative::approach_alignment(x.R, g);
  const auto below = c0 < g.threshold;
  ASSERT_GT(below.sum().item<int64_t>(), 100);
  // Poses that started below θ_thr moved towards alignment; the others never moved.
  EXPECT_TRUE((c1.masked_select(below) > c0.masked_select(below)).all().item<bool>());
  EXPECT_GT(c1.mean().item<double>(), c0.mean().item<double>() + 0.2);
  const auto above = c0 >= g.threshold;
  EXPECT_LT(test::max_abs_diff(x.R.index({above}), x0.R.index({above})), 1e-12);
  g.enabled = false;
  const auto w = at::randn({4, 3}, gen(1), kF64);
  EXPECT_TRUE(at::equal(generative::apply_approach_guidance(w, x0.R.slice(0, 0, 4), g), w));
}

// A small model with every weight randomised (adaLN-Zero would make the DiT output exactly 0).
model::GraspModel random_model(model::Method method) {
  model::ModelConfig c;
  c.method = method;
  c.perception.variant = model::Variant::HandOnly;
  c.perception.dim = 32;
  c.perception.heads = 2;
  c.dit.dim = 32;
  c.dit.depth = 1;
  c.dit.heads = 2;
  c = model::ModelConfig::from_json(c.to_json(), "test");
  torch::manual_seed(3);
  model::GraspModel m(c);
  torch::NoGradGuard ng;
  for (auto& p : m->parameters()) p.normal_(0, 0.3);
  return m;
}

TEST(Guidance, ClassifierFreeGuidanceMatchesDirectCalls) {
  auto m = random_model(model::Method::Flow);
  m->eval();
  torch::NoGradGuard ng;
  const int64_t N = 6;
  const auto y = torch::randn({N, 32}), p = torch::randn({N, 3});
  const auto R = so3::random({N}, torch::TensorOptions(), gen(2));
  const double t = 0.37;
  const auto tt = torch::full({N}, t);
  const auto cond = m->dit->forward(p, R, tt, y, {});
  const auto unc = m->dit->forward(p, R, tt, y, {}, torch::ones({N}, torch::kBool));
  ASSERT_GT(test::max_abs_diff(cond.rot, unc.rot), 1e-3);  // the null condition matters
  generative::SamplerOptions o;
  o.guidance.enabled = false;
  for (double w : {1.0, 0.0, 2.5}) {
    o.cfg_weight = w;
    const auto f = generative::model_field(m, y, {}, o)(p, R, t);
    // float32: the batched [cond; uncond] pass may round differently from two separate calls.
    const auto ev = (1 - w) * unc.trans + w * cond.trans, ew = (1 - w) * unc.rot + w * cond.rot;
    EXPECT_LT(test::max_abs_diff(f.v, ev), 1e-5 * (1 + ev.abs().max().item<double>())) << w;
    EXPECT_LT(test::max_abs_diff(f.w, ew), 1e-5 * (1 + ew.abs().max().item<double>())) << w;
  }
}

// One condition per hand shared by its grasps (group = M) equals repeating it per grasp row.
TEST(GraspSampler, GroupedConditionMatchesRepeatedRows) {
  auto m = random_model(model::Method::Flow);
  m->eval();
  torch::NoGradGuard ng;
  const int64_t U = 3, M = 4, N = U * M;
  const auto y = torch::randn({U, 32}), p = torch::randn({N, 3});
  const auto R = so3::random({N}, torch::TensorOptions(), gen(5));
  const auto drop = torch::tensor({false, true, false});
  const auto grouped = m->dit->forward(p, R, torch::full({U}, 0.3), y, {}, drop, M);
  const auto rows = m->dit->forward(p, R, torch::full({N}, 0.3), y.repeat_interleave(M, 0), {},
                                    drop.repeat_interleave(M, 0));
  EXPECT_LT(test::max_abs_diff(grouped.trans, rows.trans), 1e-4);
  EXPECT_LT(test::max_abs_diff(grouped.rot, rows.rot), 1e-4);
  EXPECT_THROW(m->dit->forward(p, R, torch::full({U}, 0.3), y, {}, {}, 5), Error);
}

TEST(GraspSampler, ShapesValidRotationsAndSeeds) {
  for (auto method : {model::Method::Flow, model::Method::Diffusion}) {
    auto m = random_model(method);
    generative::HandInputs in;
    in.hand = torch::randn({3, 55}) * 0.1;
    generative::SamplerOptions o;
    o.grasps = 5;
    o.ode.steps = 4;
    o.sde.steps = 5;
    o.cfg_weight = 1.5;
    o.keep_trajectory = true;
    o.max_rows = 7;  // forces chunking: one hand per chunk
    const auto a = generative::sample_grasps(m, in, o);
    ASSERT_EQ(a.T_wrist_grasp.sizes(), (std::vector<int64_t>{3, 5, 4, 4}));
    EXPECT_EQ(a.T_wrist_grasp.scalar_type(), torch::kDouble);
    const auto R = a.T_wrist_grasp.reshape({15, 4, 4}).slice(1, 0, 3).slice(2, 0, 3);
    EXPECT_LT(test::max_abs_diff(torch::matmul(R.transpose(1, 2), R),
                                 torch::eye(3, kF64).expand({15, 3, 3})),
              1e-9);
    EXPECT_GT(torch::det(R).min().item<double>(), 0.999);
    const size_t steps = method == model::Method::Flow ? 4 : 5;
    EXPECT_EQ(a.trajectory.t.size(), steps + 1);
    EXPECT_EQ(a.trajectory.p.back().size(0), 15);
    // The trajectory's last state is the output (in metres).
    EXPECT_LT(test::max_abs_diff(a.trajectory.p.back(),
                                 a.T_wrist_grasp.reshape({15, 4, 4}).slice(1, 0, 3).select(2, 3)),
              1e-5);
    const auto b = generative::sample_grasps(m, in, o);
    EXPECT_TRUE(torch::equal(a.T_wrist_grasp, b.T_wrist_grasp));
    o.seed = 1;
    const auto c = generative::sample_grasps(m, in, o);
    EXPECT_FALSE(torch::allclose(a.T_wrist_grasp, c.T_wrist_grasp));
  }
}

TEST(GraspSampler, OptionsJsonRoundTripAndErrors) {
  generative::SamplerOptions o;
  o.grasps = 17;
  o.ode.solver = OdeSolver::RK4;
  o.cfg_weight = 1.7;
  o.guidance.threshold = 0.5;
  const auto r = generative::SamplerOptions::from_json(o.to_json(), "x");
  EXPECT_EQ(r.grasps, 17);
  EXPECT_EQ(r.ode.solver, OdeSolver::RK4);
  EXPECT_DOUBLE_EQ(r.cfg_weight, 1.7);
  EXPECT_DOUBLE_EQ(r.guidance.threshold, 0.5);
  auto expect_error = [](const nlohmann::json& j, const std::string& what) {
    try {
      generative::SamplerOptions::from_json(j, "opts.json");
      ADD_FAILURE() << "no error for " << j.dump();
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_error({{"grasp", 3}}, "unknown sampler key 'grasp'");
  expect_error({{"grasps", 0}}, "grasps must be in");
  expect_error({{"solver", "heun"}}, "unknown ODE solver");
  expect_error({{"guidance", {{"threshold", 2.0}}}}, "threshold is a cosine");
  expect_error({{"guidance", {{"palm_axis", {0, 2, 0}}}}}, "unit vector");
  expect_error({{"cfg_weight", "high"}}, "wrong type");
  expect_error({{"time_grid", {0.0, 0.7, 0.5, 1.0}}},
               "time_grid: ode.grid: must be strictly increasing");
  const auto g = generative::SamplerOptions::from_json({{"time_grid", {0.0, 0.1, 0.5, 1.0}}}, "x");
  EXPECT_EQ(generative::ode_time_grid(g.ode).size(), 4u);
  EXPECT_EQ(generative::SamplerOptions::from_json(g.to_json(), "x").ode.grid.size(), 4u);
}

}  // namespace
}  // namespace hgf
