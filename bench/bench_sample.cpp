// Sampling latency of the `small` config (configs/small.json model: small CNN at 112 px, DiT
// small) for 1 hand x 100 grasps, HOGraspFlow with 40 Euler steps (and RK4), HOGraspDiff with 100
// Euler-Maruyama steps, CFG on (w = 1.5, two DiT rows per grasp) and off; the EMD of two
// 100-grasp sets; and the perception encoding alone. Weights are random (latency does not depend
// on them), with adaLN-Zero broken so the field is not identically zero. Each sampler runs with
// the fused DiT kernels (the default) and the autograd modules side by side (issue #18), and
// BM_DiT times one DiT evaluation of B rows (100: one hand; 200: one hand with CFG; 1600: 16
// hands) both ways; BM_SampleHands the loop for 1, 4 and 16 hands of 100 grasps (grasps/s).
//   build/bench/bench_sample --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <Eigen/Geometry>
#include <array>
#include <random>

#include "eval/emd.hpp"
#include "sampling/grasp_sampler.hpp"

namespace {

hgf::model::GraspModel small_model(hgf::model::Method method) {
  hgf::model::ModelConfig c;
  c.method = method;
  torch::manual_seed(0);
  hgf::model::GraspModel m(c);
  torch::NoGradGuard g;
  for (auto& p : m->parameters()) p.normal_(0, 0.05);
  m->eval();
  return m;
}

hgf::sampling::HandInputs one_hand(const hgf::model::GraspModel& m) {
  hgf::sampling::HandInputs in;
  in.hand = torch::randn({1, 55}) * 0.2;
  const auto S = m->config().perception.backbone.image_size;
  in.image = torch::randn({1, 3, S, S});
  return in;
}

using hgf::sampling::DiTKernels;

void BM_Sample(benchmark::State& st, hgf::model::Method method, hgf::generative::OdeSolver solver,
               double cfg, DiTKernels kernels) {
  auto m = small_model(method);
  const auto in = one_hand(m);
  hgf::sampling::SamplerOptions o;
  o.grasps = 100;
  o.ode.solver = solver;
  o.cfg_weight = cfg;
  o.dit_kernels = kernels;
  for (auto _ : st) benchmark::DoNotOptimize(hgf::sampling::sample_grasps(m, in, o));
  st.SetItemsProcessed(st.iterations() * o.grasps);
}

// Several hands of one frame in one loop: grasps/s at 1, 4 and 16 hands.
void BM_SampleHands(benchmark::State& st, DiTKernels kernels) {
  auto m = small_model(hgf::model::Method::Flow);
  const int64_t hands = st.range(0);
  hgf::sampling::HandInputs in;
  in.hand = torch::randn({hands, 55}) * 0.2;
  const auto S = m->config().perception.backbone.image_size;
  in.image = torch::randn({hands, 3, S, S});
  hgf::sampling::SamplerOptions o;
  o.grasps = 100;
  o.dit_kernels = kernels;
  for (auto _ : st) benchmark::DoNotOptimize(hgf::sampling::sample_grasps(m, in, o));
  st.SetItemsProcessed(st.iterations() * o.grasps * hands);
}

// One DiT evaluation of B rows (one condition per 100 rows), as the sampler calls it.
void BM_DiT(benchmark::State& st, DiTKernels kernels) {
  auto m = small_model(hgf::model::Method::Flow);
  const int64_t B = st.range(0), group = 100, U = B / group;
  auto& dit = m->dit;
  const auto D = dit->options().cond_dim;
  const auto p = torch::randn({B, 3});
  const auto R = std::get<0>(torch::linalg_qr(torch::randn({B, 3, 3})));
  const auto t = torch::rand({U}), y = torch::randn({U, D}), g = torch::randn({U, D});
  hgf::model::DiTWorkspace ws;
  torch::NoGradGuard ng;
  for (auto _ : st) {
    if (kernels == DiTKernels::Fused)
      benchmark::DoNotOptimize(dit->forward_fused(p, R, t, y, g, {}, group, ws));
    else
      benchmark::DoNotOptimize(dit->forward(p, R, t, y, g, {}, group));
  }
  st.SetItemsProcessed(st.iterations() * B);
  // The pass's matrix products (2B tokens; QKV, projection and the two MLP layers per block; the
  // input, modulation and output layers are < 1 % of it): the achieved rate of the whole pass.
  const auto& o = dit->options();
  const double d = static_cast<double>(o.dim), F = static_cast<double>(o.mlp_ratio * o.dim);
  const double flops = static_cast<double>(o.depth) * 2.0 * (2.0 * static_cast<double>(B)) *
                       (3 * d * d + d * d + 2 * d * F);
  st.counters["GFLOP/s"] =
      benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

// The four products of one DiT block of the bundled model (width 128, MLP 512) at B rows = 2B
// tokens, as forward_fused calls them (addmm into a reused buffer): the sgemm rate this machine
// reaches on the loop's shapes, to read BM_DiT's rate against. Run with HGF_THREADS=1 at half
// the rows to see what one chunk of the threaded pass gets.
void BM_DiTGemms(benchmark::State& st) {
  const int64_t M = 2 * st.range(0), d = 128, F = 512;
  const std::array<std::pair<int64_t, int64_t>, 4> shapes = {{{d, 3 * d}, {d, d}, {d, F}, {F, d}}};
  std::vector<torch::Tensor> a, w, b, out;
  double flops = 0;
  for (const auto& [k, n] : shapes) {
    a.push_back(torch::randn({M, k}));
    w.push_back(torch::randn({n, k}));
    b.push_back(torch::randn({n}));
    out.push_back(torch::empty({M, n}));
    flops += 2.0 * static_cast<double>(M * k * n);
  }
  torch::NoGradGuard ng;
  for (auto _ : st)
    for (size_t i = 0; i < shapes.size(); ++i) at::addmm_out(out[i], b[i], a[i], w[i].t());
  st.counters["GFLOP/s"] =
      benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

void BM_Perception(benchmark::State& st) {
  auto m = small_model(hgf::model::Method::Flow);
  const auto in = one_hand(m);
  torch::NoGradGuard g;
  for (auto _ : st) benchmark::DoNotOptimize(m->perception->forward(in.hand, in.image));
}

void BM_Emd(benchmark::State& st) {
  const int n = static_cast<int>(st.range(0)), mm = static_cast<int>(st.range(1));
  std::mt19937 rng(1);
  std::normal_distribution<double> N(0, 1);
  auto set = [&](int k) {
    hgf::PoseSet s;
    for (int i = 0; i < k; ++i) {
      Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
      T.topLeftCorner<3, 3>() =
          Eigen::Quaterniond(N(rng), N(rng), N(rng), N(rng)).normalized().toRotationMatrix();
      T.topRightCorner<3, 1>() = 0.05 * Eigen::Vector3d(N(rng), N(rng), N(rng));
      s.push_back(T);
    }
    return s;
  };
  const auto a = set(n), b = set(mm);
  for (auto _ : st) benchmark::DoNotOptimize(hgf::eval::emd(a, b));
}

using hgf::generative::OdeSolver;
using hgf::model::Method;
constexpr auto kF = DiTKernels::Fused;
constexpr auto kM = DiTKernels::Modules;
BENCHMARK_CAPTURE(BM_Sample, flow_euler40, Method::Flow, OdeSolver::Euler, 1.0, kF)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Sample, flow_euler40_modules, Method::Flow, OdeSolver::Euler, 1.0, kM)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Sample, flow_euler40_cfg, Method::Flow, OdeSolver::Euler, 1.5, kF)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Sample, flow_euler40_cfg_modules, Method::Flow, OdeSolver::Euler, 1.5, kM)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Sample, flow_rk4_40, Method::Flow, OdeSolver::RK4, 1.0, kF)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Sample, diffusion_em100, Method::Diffusion, OdeSolver::Euler, 1.0, kF)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Sample, diffusion_em100_modules, Method::Diffusion, OdeSolver::Euler, 1.0, kM)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SampleHands, fused, kF)
    ->Arg(1)
    ->Arg(4)
    ->Arg(16)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SampleHands, modules, kM)
    ->Arg(1)
    ->Arg(4)
    ->Arg(16)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_DiT, fused, kF)->Arg(100)->Arg(200)->Arg(1600)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_DiT, modules, kM)
    ->Arg(100)
    ->Arg(200)
    ->Arg(1600)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DiTGemms)->Arg(50)->Arg(100)->Arg(800)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Perception)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Emd)->Args({100, 100})->Args({100, 64})->Unit(benchmark::kMillisecond);

}  // namespace
