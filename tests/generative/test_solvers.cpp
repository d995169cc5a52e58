// Solvers and guidance against closed forms: constant body velocities, an ODE whose solution is
// known, convergence orders, the exact marginal field of a Gaussian -> mixture flow, the exact
// score of a point mass under the VE diffusion and finite differences of the guidance gradient.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "core/error.hpp"
#include "eval/emd.hpp"
#include "generative/guidance.hpp"
#include "generative/solvers.hpp"
#include "geometry/igso3.hpp"
#include "geometry/se3.hpp"
#include "geometry/so3.hpp"
#include "support/helpers.hpp"

namespace hgf {
namespace {

using generative::OdeOptions;
using generative::OdeSolver;
using r3so3::Pose;
using r3so3::Tangent;

at::Generator gen(uint64_t s) {
  return at::detail::createCPUGenerator(s);
}
const auto kF64 = at::TensorOptions().dtype(at::kDouble);

Pose random_state(int64_t N, uint64_t seed) {
  auto g = gen(seed);
  return {at::randn({N, 3}, g, kF64), so3::random({N}, kF64, g)};
}

PoseSet to_set(const at::Tensor& p, const at::Tensor& R) {
  const auto T = se3::from_rt(R, p).contiguous();
  PoseSet out(static_cast<size_t>(T.size(0)));
  for (size_t k = 0; k < out.size(); ++k)
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) out[k](r, c) = T[static_cast<int64_t>(k)][r][c].item<double>();
  return out;
}

TEST(Solvers, ConstantBodyVelocityIntegratesToExp) {
  for (auto solver : {OdeSolver::Euler, OdeSolver::RK4})
    for (auto st : {test::State::Identity, test::State::NearIdentity, test::State::Random}) {
      const auto x0 = random_state(16, 3);
      const auto w = test::rotvecs(st, at::kDouble, 16);
      const auto v = at::randn({16, 3}, gen(4), kF64);
      const generative::Field f = [&](const Pose&, double) { return Tangent{v, w}; };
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
TEST(Solvers, Rk4MatchesClosedFormAndBeatsEuler) {
  const auto x0 = random_state(32, 5);
  const auto target = random_state(32, 6);
  // Keep φ away from π, where Log is discontinuous.
  const auto phi = so3::rminus(target.R, x0.R) * 0.9;
  const auto Rstar = so3::rplus(x0.R, phi);
  const generative::Field f = [&](const Pose& x, double) {
    const auto& p = x.p;
    const auto& R = x.R;
    return Tangent{target.p - p, so3::rminus(Rstar, R)};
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
TEST(Solvers, Rk4IsFourthOrderOnNonCommutingField) {
  const auto x0 = random_state(8, 9);
  const auto a = at::randn({8, 3}, gen(10), kF64), b = at::randn({8, 3}, gen(11), kF64) * 2;
  const generative::Field f = [&](const Pose& x, double t) {
    const auto& p = x.p;
    return Tangent{at::sin(p) * t, a + t * b + (t * t) * at::cross(a, b, 1)};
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

TEST(Solvers, TimeGridValidation) {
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
TEST(Solvers, ClosedFormFieldRecoversMixture) {
  const auto centers =
      at::tensor({0.3, 0.0, 0.0, -0.2, 0.25, 0.0, 0.0, -0.1, 0.3}, kF64).reshape({3, 3});
  const auto Rstar = so3::exp(at::tensor({0.4, -0.8, 0.3}, kF64)).unsqueeze(0);
  const generative::Field f = [&](const Pose& x, double t) {
    const auto& p = x.p;
    const auto& R = x.R;
    const double s = std::max(1 - t, 1e-4);
    const auto d = p.unsqueeze(1) - t * centers.unsqueeze(0);        // [N, K, 3]
    const auto w = at::softmax(-d.pow(2).sum(-1) / (2 * s * s), 1);  // [N, K]
    const auto mean = at::matmul(w, centers);
    return Tangent{(mean - p) / s, so3::rminus(Rstar.expand_as(R), R) / s};
  };
  const int64_t N = 300;
  auto g = gen(21);
  const Pose x0{at::randn({N, 3}, g, kF64), so3::random({N}, kF64, g)};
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
TEST(Solvers, ReverseSdeRecoversPointMassWithTheRightSpread) {
  generative::ScoreOptions sched;
  sched.alpha_p = 1.0;
  sched.alpha_q = 2.0;
  sched.t_min = 0.01;
  const auto pstar = at::tensor({0.2, -0.1, 0.3}, kF64);
  const auto Rstar = so3::exp(at::tensor({-0.5, 0.2, 0.9}, kF64));
  const generative::Field score = [&](const Pose& x, double t) {
    const auto& p = x.p;
    const auto& R = x.R;
    const auto eps = at::full({p.size(0)}, 0.5 * sched.alpha_q * t, kF64);
    const auto phi = so3::rminus(R, Rstar.expand_as(R));  // R = R* Exp(φ)
    return Tangent{-(p - pstar) / (sched.alpha_p * t), igso3::score(phi, eps)};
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

// The guidance's row loop (CPU, contiguous, no autograd) against its definition built from
// approach_alignment and approach_gradient, in float32 and float64, with axes other than the
// defaults and a threshold that leaves rows on both sides; with autograd on (the tensor path)
// the same values.
TEST(Guidance, RowLoopMatchesTheTensorDefinition) {
  generative::ApproachGuidance g;
  g.weight = 0.3;
  g.threshold = 0.1;
  g.palm_axis = {0.6, 0.0, 0.8};
  g.approach_axis = {0.0, -1.0, 0.0};
  for (auto dt : {at::kFloat, at::kDouble}) {
    const auto R = so3::exp(test::rotvecs(test::State::Random, dt, 200));
    const auto w = at::randn({200, 3}, gen(3), kF64).to(dt);
    const auto active = (generative::approach_alignment(R, g) < g.threshold).to(dt);
    ASSERT_GT(active.sum().item<double>(), 20);
    ASSERT_LT(active.sum().item<double>(), 180);
    const auto ref = w + g.weight * active.unsqueeze(1) * generative::approach_gradient(R, g);
    const double tol = dt == at::kDouble ? 1e-14 : 1e-6;
    EXPECT_LT(test::max_abs_diff(generative::apply_approach_guidance(w, R, g), ref), tol);
    const auto wg = w.clone().set_requires_grad(true);
    const auto viaTensors = generative::apply_approach_guidance(wg, R, g);
    EXPECT_TRUE(viaTensors.requires_grad());
    EXPECT_LT(test::max_abs_diff(viaTensors.detach(), ref), tol);
  }
}

TEST(Guidance, IncreasesAlignmentOnlyBelowThreshold) {
  generative::ApproachGuidance g;
  g.weight = 2.0;
  const auto x0 = random_state(256, 41);
  const auto c0 = generative::approach_alignment(x0.R, g);
  const generative::Field f = [&](const Pose& x, double) {
    const auto& p = x.p;
    const auto& R = x.R;
    return Tangent{at::zeros_like(p), generative::apply_approach_guidance(at::zeros_like(p), R, g)};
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

}  // namespace
}  // namespace hgf
