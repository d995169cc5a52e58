// Training throughput of the `small` config (configs/small.json model, batch 32 x 4 grasps):
// one optimiser step (perception + DiT forward/backward + AdamW) on a synthetic batch, for flow
// and diffusion, with the peak resident memory of the process as a counter.
//   build/bench/bench_train --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <unistd.h>
#include <filesystem>

#include "data/synth.hpp"
#include "train/trainer.hpp"

namespace {

const std::string& data_dir() {
  static const std::string d = [] {
    const auto dir =
        std::filesystem::temp_directory_path() / ("hgf_bench_train_" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir);
    hgf::data::SynthRunOptions r;
    r.samples = 64;
    r.quiet = true;
    hgf::data::run_synth(dir.string(), {}, r);
    return dir.string();
  }();
  return d;
}

void BM_TrainStep(benchmark::State& st, hgf::model::Method method) {
  hgf::train::TrainConfig cfg;
  cfg.model.method = method;
  const hgf::data::Dataset ds(data_dir(), "train");
  hgf::model::GraspModel m(cfg.model);
  torch::optim::AdamW opt(m->parameters(), torch::optim::AdamWOptions(cfg.lr));
  std::vector<int64_t> idx(static_cast<size_t>(cfg.batch));
  for (size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<int64_t>(i) % ds.size();
  const auto b = hgf::train::make_batch(ds, idx, 1, cfg.grasps_per_item, true);
  int64_t step = 0;
  for (auto _ : st) {
    const auto L = hgf::train::compute_loss(m, b, cfg, at::detail::createCPUGenerator(step++));
    opt.zero_grad();
    L.total.backward();
    opt.step();
  }
  st.SetItemsProcessed(st.iterations() * cfg.batch);
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  st.counters["peak_rss_MB"] = static_cast<double>(ru.ru_maxrss) / 1024.0;
}

void BM_MakeBatch(benchmark::State& st) {
  const hgf::data::Dataset ds(data_dir(), "train");
  std::vector<int64_t> idx(32);
  for (size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<int64_t>(i) % ds.size();
  for (auto _ : st) benchmark::DoNotOptimize(hgf::train::make_batch(ds, idx, 1, 4, true));
  st.SetItemsProcessed(st.iterations() * 32);
}

BENCHMARK_CAPTURE(BM_TrainStep, flow, hgf::model::Method::Flow)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_TrainStep, diffusion, hgf::model::Method::Diffusion)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_MakeBatch)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
