// Hand model forward passes (vertices + joints) for a batch of 256, float32 and float64.
//   build/bench/bench_hand --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <ATen/ATen.h>
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <memory>

#include "core/npy.hpp"
#include "hand/mano.hpp"
#include "hand/procedural.hpp"

namespace {

void run(benchmark::State& st, const hgf::hand::HandModel& m, at::ScalarType dt) {
  const int64_t B = 256;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(1);
  const auto opts = at::TensorOptions().dtype(dt);
  const hgf::hand::HandInput in{hgf::hand::ProceduralHand::random_pose(B, gen).to(dt),
                                0.5 * at::randn({B, 10}, gen, opts), at::randn({B, 3}, gen, opts),
                                at::randn({B, 3}, gen, opts)};
  for (auto _ : st) benchmark::DoNotOptimize(m.forward(in).vertices);
  st.SetItemsProcessed(st.iterations() * B);
}

void BM_ProceduralForward256_f32(benchmark::State& st) {
  static const hgf::hand::ProceduralHand h;
  run(st, h, at::kFloat);
}
void BM_ProceduralForward256_f64(benchmark::State& st) {
  static const hgf::hand::ProceduralHand h;
  run(st, h, at::kDouble);
}
// MANO itself cannot be shipped: by default the bench writes a random MANO-format .npz (dense
// pose blend shapes, as in the real model) and times that; HGF_MANO_NPZ=/path/MANO_RIGHT.npz
// times the real file.
std::string mano_path() {
  if (const char* p = std::getenv("HGF_MANO_NPZ")) return p;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(2);
  const auto o = at::TensorOptions().dtype(at::kDouble);
  auto arr = [](const at::Tensor& t, const char* dt = "f8") {
    const auto c = t.contiguous();
    return hgf::npy::Array{
        dt, c.sizes().vec(),
        std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel())};
  };
  const hgf::hand::ProceduralHand ph;
  const auto& d = ph.data();
  std::map<std::string, hgf::npy::Array> m;
  m["v_template"] = arr(d.v_template);
  m["shapedirs"] = arr(d.shapedirs);
  m["posedirs"] = arr(1e-3 * at::randn({778, 3, 135}, gen, o));
  m["J_regressor"] = arr(d.J_regressor);
  m["weights"] = arr(d.weights);
  auto kt = at::zeros({2, 16}, o);
  for (int64_t j = 1; j < 16; ++j)
    kt[0][j] = static_cast<double>(d.parents[static_cast<size_t>(j)]);
  m["kintree_table"] = arr(kt, "i8");
  m["f"] = arr(d.faces.to(at::kDouble), "i8");
  m["hands_components"] = arr(d.hands_components);
  m["hands_mean"] = arr(d.hands_mean);
  const std::string path = "/tmp/hgf_bench_mano.npz";
  hgf::npy::write_npz(path, m);
  return path;
}

void BM_ManoForward256_f32(benchmark::State& st) {
  static const hgf::hand::ManoModel m(mano_path());
  run(st, m, at::kFloat);
}

BENCHMARK(BM_ProceduralForward256_f32)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ProceduralForward256_f64)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ManoForward256_f32)->Unit(benchmark::kMillisecond);

}  // namespace
