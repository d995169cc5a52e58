// Geometry throughput on 1e5 poses (float32, the training dtype). Run:
//   build/bench/bench_geometry --benchmark_repetitions=5 --benchmark_report_aggregates_only
#include <ATen/ATen.h>
#include <benchmark/benchmark.h>

#include "geometry/igso3.hpp"
#include "geometry/r3so3.hpp"
#include "geometry/so3.hpp"

namespace {

constexpr int64_t kN = 100000;

at::Tensor rotvecs() {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(1);
  return at::randn({kN, 3}, gen, at::kFloat);
}

void BM_So3Exp(benchmark::State& st) {
  const auto phi = rotvecs();
  for (auto _ : st) benchmark::DoNotOptimize(hgf::so3::exp(phi));
  st.SetItemsProcessed(st.iterations() * kN);
}
void BM_So3Log(benchmark::State& st) {
  const auto R = hgf::so3::exp(rotvecs());
  for (auto _ : st) benchmark::DoNotOptimize(hgf::so3::log(R));
  st.SetItemsProcessed(st.iterations() * kN);
}
void BM_GeodesicDistance(benchmark::State& st) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(2);
  const hgf::r3so3::Pose a{at::randn({kN, 3}, gen, at::kFloat), hgf::so3::exp(rotvecs())};
  const hgf::r3so3::Pose b{at::randn({kN, 3}, gen, at::kFloat), hgf::so3::exp(rotvecs().flip(0))};
  for (auto _ : st) benchmark::DoNotOptimize(hgf::r3so3::distance(a, b));
  st.SetItemsProcessed(st.iterations() * kN);
}
void BM_Igso3Score(benchmark::State& st) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(3);
  const auto eps = at::rand({kN}, gen, at::kFloat) * 2 + 1e-3;
  const auto phi = hgf::igso3::sample(eps, gen);
  for (auto _ : st) benchmark::DoNotOptimize(hgf::igso3::score(phi, eps));
  st.SetItemsProcessed(st.iterations() * kN);
}
void BM_Igso3SampleBatch256(benchmark::State& st) {
  // One training batch: 256 distinct noise levels.
  auto gen = at::make_generator<at::CPUGeneratorImpl>(4);
  const auto eps = at::rand({256}, gen, at::kFloat) * 2 + 1e-3;
  for (auto _ : st) benchmark::DoNotOptimize(hgf::igso3::sample(eps, gen));
  st.SetItemsProcessed(st.iterations() * 256);
}

BENCHMARK(BM_So3Exp)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_So3Log)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_GeodesicDistance)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Igso3Score)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Igso3SampleBatch256)->Unit(benchmark::kMillisecond);

}  // namespace
