// Training throughput of the `small` config (configs/small.json model, batch 32 x 4 grasps):
// one optimiser step (perception + DiT forward/backward + AdamW) on a synthetic batch, for flow
// and diffusion, with the peak resident memory of the process as a counter; and the gradient
// all-reduce of a data-parallel step (two ranks over loopback Gloo, as two threads here).
// One process x 2 threads against 2 ranks x 1 thread, end to end: bench/train_scaling.py.
//   build/bench/bench_train --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <filesystem>
#include <thread>

#include "data/synth.hpp"
#include "train/distributed.hpp"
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

void BM_TrainStep(benchmark::State& st, hgf::model::Method method,
                  hgf::train::Precision precision = hgf::train::Precision::FP32) {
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
    const auto L =
        hgf::train::compute_loss(m, b, cfg, at::detail::createCPUGenerator(step++), precision);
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

int free_port() {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a);
  ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(s);
  return ntohs(a.sin_port);
}

// The default model's gradients averaged over 2 ranks (in train()'s default buckets): the
// communication a data-parallel step adds. Both ranks are threads of this process, each with its
// own Gloo group over loopback; the peer runs exactly the benchmark's fixed iteration count.
void BM_GradientAllReduce(benchmark::State& st) {
  hgf::Launch l;
  l.world = 2;
  l.launcher = "bench";
  l.master_addr = "127.0.0.1";
  l.master_port = free_port();
  const auto grads = [] {
    hgf::model::GraspModel m(hgf::train::TrainConfig{}.model);
    std::vector<torch::Tensor> ps;
    for (auto& p : m->parameters()) {
      p.mutable_grad() = torch::randn_like(p);
      ps.push_back(p);
    }
    return ps;
  };
  const int64_t n = st.max_iterations;
  std::thread peer([&] {
    auto pl = l;
    pl.rank = 1;
    hgf::train::Communicator c(pl, 120);
    const auto ps = grads();
    for (int64_t i = 0; i < n; ++i)
      c.average_gradients(ps, hgf::train::DataParallelOptions{}.bucket_bytes, "bench");
  });
  hgf::train::Communicator c(l, 120);
  const auto ps = grads();
  double bytes = 0;
  for (const auto& p : ps) bytes += static_cast<double>(p.numel()) * 4;
  for (auto _ : st)
    c.average_gradients(ps, hgf::train::DataParallelOptions{}.bucket_bytes, "bench");
  peer.join();
  st.counters["grad_MB"] = bytes / 1e6;
  st.SetBytesProcessed(st.iterations() * static_cast<int64_t>(bytes));
}

BENCHMARK_CAPTURE(BM_TrainStep, flow, hgf::model::Method::Flow)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
// bf16 autocast on the CPU (train --precision bf16): on this machine's CPU LibTorch the
// products go through oneDNN's bfloat16 kernels where the CPU has them.
BENCHMARK_CAPTURE(BM_TrainStep, flow_bf16, hgf::model::Method::Flow, hgf::train::Precision::BF16)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_TrainStep, diffusion, hgf::model::Method::Diffusion)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_MakeBatch)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GradientAllReduce)->Iterations(40)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
