// Grasp supervision throughput: antipodal sampling (rays + FCL) on primitives.
//   build/bench/bench_labels --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include "labels/antipodal.hpp"

namespace {

void BM_AntipodalCylinder200(benchmark::State& st) {
  const hgf::labels::RayCaster caster(hgf::labels::make_cylinder(0.025, 0.12, 64));
  const auto g = hgf::labels::default_gripper();
  hgf::labels::AntipodalOptions o;
  o.num_points = 200;
  int64_t grasps = 0;
  for (auto _ : st)
    grasps += static_cast<int64_t>(hgf::labels::sample_antipodal(caster, g, o).grasps.size());
  st.counters["grasps_per_call"] =
      static_cast<double>(grasps) / static_cast<double>(st.iterations());
}

void BM_RayClosestSphere(benchmark::State& st) {
  const hgf::labels::RayCaster caster(hgf::labels::make_sphere(0.05, 48, 96));
  int64_t n = 0;
  for (auto _ : st) {
    const double a = 0.001 * static_cast<double>(n++ % 1000);
    benchmark::DoNotOptimize(caster.closest({0.3 * std::cos(a), 0.3 * std::sin(a), 0.01},
                                            {-std::cos(a), -std::sin(a), 0}));
  }
  st.SetItemsProcessed(st.iterations());
}

BENCHMARK(BM_AntipodalCylinder200)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RayClosestSphere);

}  // namespace
