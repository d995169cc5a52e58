// Dataset synthesis throughput (issue target: >= 20 samples/s on 2 cores).
//   build/bench/bench_data --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// BM_SynthSample: one sample on one thread after the per-instance grasp cache is warm (the steady
// state of a long run); BM_SynthRun: a whole `synth` run of 96 samples on all cores, shard write
// included (cold caches: every instance's antipodal grasps are computed once per run).
#include <benchmark/benchmark.h>

#include <unistd.h>
#include <filesystem>
#include <thread>

#include "data/synth.hpp"

namespace {

void BM_SynthSample(benchmark::State& st) {
  const hgf::data::SynthWorld world({}, 1);
  for (int64_t i = 0; i < 96 * 2; ++i) world.generate(i);  // warm: every instance seen
  int64_t i = 1000;
  for (auto _ : st) benchmark::DoNotOptimize(world.generate(i++));
  st.SetItemsProcessed(st.iterations());
}

void BM_SynthRun(benchmark::State& st) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("hgf_bench_synth_" + std::to_string(::getpid()));
  hgf::data::SynthRunOptions run;
  run.samples = 96;
  run.shard_size = 96;
  for (auto _ : st) {
    std::filesystem::remove_all(dir);
    hgf::data::run_synth(dir.string(), {}, run);
  }
  std::filesystem::remove_all(dir);
  st.SetItemsProcessed(st.iterations() * run.samples);
  st.counters["threads"] = std::thread::hardware_concurrency();
}

BENCHMARK(BM_SynthSample)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SynthRun)->Unit(benchmark::kMillisecond)->Iterations(2)->UseRealTime();

}  // namespace
