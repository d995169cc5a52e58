// sampling/: grasp generation with a model. Classifier-free guidance against direct network
// calls, a grouped condition against explicitly repeated rows, valid rotations and seeded
// reproducibility, and the sampler options' JSON (round trip of every option, errors by name).
#include "sampling/grasp_sampler.hpp"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <array>
#include <cmath>
#include <limits>

#include "core/error.hpp"
#include "geometry/so3.hpp"
#include "hand/layout.hpp"
#include "support/errors.hpp"
#include "support/helpers.hpp"

namespace hgf {
namespace {

using generative::OdeSolver;

at::Generator gen(uint64_t s) {
  return at::detail::createCPUGenerator(s);
}
const auto kF64 = at::TensorOptions().dtype(at::kDouble);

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

// A field that stops being finite (here a weight set to infinity, as a diverging solve does) is
// an error naming the sampler's weights, not LibTorch's SVD failure a step later.
TEST(GraspSampler, ANonFiniteFieldIsAClearError) {
  auto m = random_model(model::Method::Flow);
  {
    torch::NoGradGuard ng;
    m->dit->parameters().back().fill_(std::numeric_limits<float>::infinity());
  }
  sampling::SamplerOptions o;
  o.grasps = 4;
  o.ode.steps = 2;
  const auto e = test::error_of([&] {
    sampling::HandInputs in;
    in.hand = torch::zeros({1, hand::kHandInputDim});
    sampling::sample_grasps(m, in, o);
  });
  EXPECT_NE(e.find("sample_grasps: the velocity field is not finite at t = 0"), std::string::npos)
      << e;
  EXPECT_NE(e.find("lower the weights or use more solver steps"), std::string::npos) << e;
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
  ASSERT_GT(test::max_abs_diff(cond.w, unc.w), 1e-3);  // the null condition matters
  sampling::SamplerOptions o;
  o.guidance.enabled = false;
  for (double w : {1.0, 0.0, 2.5}) {
    o.cfg_weight = w;
    const auto f = sampling::model_field(m, y, {}, o)({p, R}, t);
    // float32: the batched [cond; uncond] pass may round differently from two separate calls.
    const auto ev = (1 - w) * unc.v + w * cond.v, ew = (1 - w) * unc.w + w * cond.w;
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
  EXPECT_LT(test::max_abs_diff(grouped.v, rows.v), 1e-4);
  EXPECT_LT(test::max_abs_diff(grouped.w, rows.w), 1e-4);
  EXPECT_THROW(m->dit->forward(p, R, torch::full({U}, 0.3), y, {}, {}, 5), Error);
}

TEST(GraspSampler, ShapesValidRotationsAndSeeds) {
  for (auto method : {model::Method::Flow, model::Method::Diffusion}) {
    auto m = random_model(method);
    sampling::HandInputs in;
    in.hand = torch::randn({3, 55}) * 0.1;
    sampling::SamplerOptions o;
    o.grasps = 5;
    o.ode.steps = 4;
    o.sde.steps = 5;
    o.cfg_weight = 1.5;
    o.keep_trajectory = true;
    o.max_rows = 7;  // forces chunking: one hand per chunk
    const auto a = sampling::sample_grasps(m, in, o);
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
    const auto b = sampling::sample_grasps(m, in, o);
    EXPECT_TRUE(torch::equal(a.T_wrist_grasp, b.T_wrist_grasp));
    o.seed = 1;
    const auto c = sampling::sample_grasps(m, in, o);
    EXPECT_FALSE(torch::allclose(a.T_wrist_grasp, c.T_wrist_grasp));
  }
}

TEST(GraspSampler, OptionsJsonRoundTripAndErrors) {
  sampling::SamplerOptions o;
  o.grasps = 17;
  o.ode.solver = OdeSolver::RK4;
  o.cfg_weight = 1.7;
  o.guidance.threshold = 0.5;
  o.guidance.approach_axis = {1, 0, 0};
  o.max_rows = 123;
  const auto r = sampling::SamplerOptions::from_json(o.to_json(), "x");
  // Every option survives the round trip (to_json once dropped max_rows and approach_axis).
  EXPECT_EQ(r.to_json(), o.to_json());
  EXPECT_EQ(r.max_rows, 123);
  EXPECT_EQ(r.guidance.approach_axis, (std::array<double, 3>{1, 0, 0}));
  EXPECT_EQ(r.grasps, 17);
  EXPECT_EQ(r.ode.solver, OdeSolver::RK4);
  EXPECT_DOUBLE_EQ(r.cfg_weight, 1.7);
  EXPECT_DOUBLE_EQ(r.guidance.threshold, 0.5);
  auto expect_error = [](const nlohmann::json& j, const std::string& what) {
    try {
      sampling::SamplerOptions::from_json(j, "opts.json");
      ADD_FAILURE() << "no error for " << j.dump();
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_error({{"grasp", 3}}, "opts.json: unknown field 'grasp'");
  expect_error({{"guidance", {{"wieght", 1}}}}, "opts.json: unknown field 'guidance.wieght'");
  expect_error({{"flow_steps", 1000000000}}, "flow_steps and sde_steps must be in [1, 10000]");
  expect_error({{"guidance", {{"approach_axis", {0, 0, 3}}}}},
               "approach_axis must be a unit vector");
  expect_error({{"grasps", 0}}, "grasps must be in");
  expect_error({{"solver", "heun"}},
               "opts.json: field 'solver': unknown ODE solver 'heun' (expected euler or rk4)");
  // Counts, steps and seeds are integers: nlohmann alone would truncate 1.5 and wrap -1.
  expect_error({{"grasps", 1.5}}, "opts.json: field 'grasps' must be an integer, got 1.5");
  expect_error({{"seed", -1}}, "opts.json: field 'seed' must be a non-negative integer, got -1");
  expect_error({{"flow_steps", 2.5}}, "field 'flow_steps' must be an integer, got 2.5");
  // Weights far beyond use overflow float32 within a step: bounded, with the number.
  expect_error({{"cfg_weight", 1e308}}, "cfg_weight must be finite and at most 100 in magnitude");
  expect_error({{"guidance", {{"weight", 1e9}}}}, "guidance.weight must be in [0, 100]");
  expect_error({{"guidance", {{"threshold", 2.0}}}}, "threshold is a cosine");
  expect_error({{"guidance", {{"palm_axis", {0, 2, 0}}}}}, "unit vector");
  expect_error({{"cfg_weight", "high"}}, "wrong type");
  expect_error({{"time_grid", {0.0, 0.7, 0.5, 1.0}}},
               "time_grid: ode.grid: must be strictly increasing");
  const auto g = sampling::SamplerOptions::from_json({{"time_grid", {0.0, 0.1, 0.5, 1.0}}}, "x");
  EXPECT_EQ(generative::ode_time_grid(g.ode).size(), 4u);
  EXPECT_EQ(sampling::SamplerOptions::from_json(g.to_json(), "x").ode.grid.size(), 4u);
}

}  // namespace
}  // namespace hgf
