// Data-parallel training (train/distributed, issue #20) judged against one process: two CPU ranks
// over Gloo on loopback, launched by hand (torchrun's environment set by the test) and by
// torchrun itself, end with the weights of a single process that splits each step's batch the
// same way (accumulate 2); a resumed two-rank run ends with the uninterrupted run's weights; a
// killed rank makes the other fail with a message within the collective timeout.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <ATen/ATen.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>

#include "core/safetensors.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"
#include "support/tiny_data.hpp"
#include "support/tiny_model.hpp"
#include "train/distributed.hpp"
#include "train/trainer.hpp"

namespace hgf {
namespace {

namespace sfs = std::filesystem;

std::string tmpdir(const std::string& name) {
  return test::scratch_dir("dist", name);
}

// A free loopback port (bound to 0, read back, released: the ranks bind it a moment later).
int free_port() {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof a;
  EXPECT_EQ(::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  EXPECT_EQ(::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len), 0);
  ::close(s);
  return ntohs(a.sin_port);
}

// A shell command started in the background, its output to `log`. The launch variables this
// test process may have inherited (a CI job under Slurm or torchrun) are cleared first, so each
// child sees only the ones its command sets.
const char* const kClearLaunch =
    "unset RANK WORLD_SIZE LOCAL_RANK MASTER_ADDR MASTER_PORT TORCHELASTIC_USE_AGENT_STORE "
    "TORCHELASTIC_RESTART_COUNT SLURM_PROCID SLURM_NTASKS SLURM_STEP_NUM_TASKS SLURM_LOCALID; ";
struct Child {
  pid_t pid = -1;
  std::string log;
  Child(const std::string& command, const std::string& log_path) : log(log_path) {
    const std::string full = kClearLaunch + command;
    pid = ::fork();
    if (pid == 0) {  // only exec-safe calls between fork and exec
      const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(fd, 1);
      ::dup2(fd, 2);
      ::execl("/bin/sh", "sh", "-c", full.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
  }
  // Exit status, or -1 if it was still running after `seconds` (it is then killed).
  int wait(double seconds) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    int status = 0;
    while (::waitpid(pid, &status, WNOHANG) == 0) {
      if (std::chrono::steady_clock::now() > until) {
        ::kill(pid, SIGKILL);
        ::waitpid(pid, &status, 0);
        return -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  std::string output() const {
    std::ifstream in(log);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
};

// Copies of one set of parameters for each rank's thread, made before the threads start: the
// global random generator is not for two threads at once.
std::vector<at::Tensor> copies(const std::vector<at::Tensor>& ps) {
  std::vector<at::Tensor> out;
  for (const auto& p : ps) out.push_back(p.detach().clone().set_requires_grad(p.requires_grad()));
  return out;
}

// Runs body(rank, communicator) on two ranks as threads of this process over loopback; returns
// each rank's error message ("" when it threw none).
std::vector<std::string> on_two_threads(
    const std::function<void(int, train::Communicator&)>& body) {
  const int port = free_port();
  std::vector<std::string> errors(2);
  std::vector<std::thread> ranks;
  for (int r = 0; r < 2; ++r)
    ranks.emplace_back([&, r] {
      Launch l;
      l.rank = r, l.world = 2, l.local_rank = r, l.launcher = "torchrun";
      l.master_addr = "127.0.0.1", l.master_port = port;
      try {
        train::Communicator comm(l, 30);
        body(r, comm);
      } catch (const std::exception& e) {
        errors[static_cast<size_t>(r)] = e.what();
      }
    });
  for (auto& t : ranks) t.join();
  return errors;
}

// Gradients of several sizes in 1 KiB buckets (several tensors share one, a 4000-byte one is a
// bucket of its own) become (g0 + g1) / 2 computed here element by element; a parameter without
// a gradient is skipped on both ranks.
TEST(Communicator, AveragesGradientsAcrossSeveralBuckets) {
  const std::vector<int64_t> sizes{3, 100, 1000, 7, 64, 255};
  const auto grad_of = [](int rank, size_t t, int64_t i) {
    return static_cast<float>((rank + 1) * std::sin(0.37 * static_cast<double>(i) + t) +
                              0.1 * rank);
  };
  std::vector<std::vector<at::Tensor>> params(2);
  const auto errors = on_two_threads([&](int r, train::Communicator& comm) {
    auto& ps = params[static_cast<size_t>(r)];
    for (size_t t = 0; t < sizes.size(); ++t) {
      // tensor 2 is 2-D: the copy back keeps the gradient's shape
      auto p = (t == 2 ? at::zeros({10, 100}) : at::zeros({sizes[t]})).set_requires_grad(true);
      if (t != 3) {  // parameter 3 has no gradient
        auto g = at::empty({sizes[t]});
        for (int64_t i = 0; i < sizes[t]; ++i) g[i] = grad_of(r, t, i);
        p.mutable_grad() = g.view(p.sizes());
      }
      ps.push_back(p);
    }
    comm.average_gradients(ps, 1024, "the test's gradient average");
  });
  ASSERT_EQ(errors, std::vector<std::string>(2, "")) << errors[0] << " / " << errors[1];
  for (int r = 0; r < 2; ++r)
    for (size_t t = 0; t < sizes.size(); ++t) {
      const auto& g = params[static_cast<size_t>(r)][t].grad();
      if (t == 3) {
        EXPECT_FALSE(g.defined());
        continue;
      }
      EXPECT_EQ(g.sizes(), params[static_cast<size_t>(r)][t].sizes());
      const auto flat = g.reshape({-1});
      ASSERT_EQ(flat.numel(), sizes[t]);
      for (int64_t i = 0; i < sizes[t]; ++i)
        ASSERT_EQ(flat[i].item<float>(), (grad_of(0, t, i) + grad_of(1, t, i)) * 0.5f)
            << "rank " << r << " tensor " << t << " element " << i;
    }
}

// The overlapped reducer against sums done here: three micro-batches per step (the last one
// armed) of a small network on each rank, its gradients in 1 KiB buckets, a parameter the loss
// never uses, and three steps (the first decides which parameters are left out). Every .grad()
// must equal (G0 + G1) / 2, with G_r the rank's gradient accumulated over its micro-batches as
// autograd alone accumulates it (a twin network without hooks, run on the same inputs).
TEST(GradientReducer, OverlappedBucketsAverageWhatAutogradAccumulated) {
  const auto make_params = [] {
    at::manual_seed(3);
    return std::vector<at::Tensor>{at::randn({16, 8}).set_requires_grad(true),
                                   at::randn({16}).set_requires_grad(true),
                                   at::randn({300}).set_requires_grad(true),  // its own bucket
                                   at::randn({5}).set_requires_grad(true),    // never used
                                   at::randn({4, 16}).set_requires_grad(true),
                                   at::randn({4}).set_requires_grad(true),
                                   at::randn({3})};  // frozen: no gradient wanted
  };
  // The loss of micro-batch a of step s on rank r: a two-layer network on rank-specific inputs.
  const auto loss = [](const std::vector<at::Tensor>& p, int r, int s, int a) {
    const auto x =
        at::sin(at::arange(40, at::kFloat).reshape({5, 8}) * (0.1 + 0.07 * r) + s + 0.3 * a);
    const auto h = at::tanh(at::matmul(x, p[0].t()) + p[1]);
    const auto z = at::matmul(h, p[4].t()) + p[5];
    return (z * z).mean() + (p[2] * p[2]).sum() * (0.01 * (r + 1)) + p[6].sum();
  };
  constexpr int kSteps = 3, kMicro = 3;
  // Expected: each rank's accumulated gradients from twins without hooks, then averaged here.
  std::vector<std::vector<at::Tensor>> expected(kSteps);  // [step][param]
  {
    std::vector<std::vector<at::Tensor>> twins{make_params(), make_params()};
    for (int s = 0; s < kSteps; ++s) {
      std::vector<std::vector<at::Tensor>> acc(2);
      for (int r = 0; r < 2; ++r) {
        for (auto& p : twins[static_cast<size_t>(r)])
          if (p.grad().defined()) p.mutable_grad().zero_();
        for (int a = 0; a < kMicro; ++a) loss(twins[static_cast<size_t>(r)], r, s, a).backward();
        for (auto& p : twins[static_cast<size_t>(r)])
          acc[static_cast<size_t>(r)].push_back(p.grad().defined() ? p.grad().clone()
                                                                   : at::Tensor());
      }
      for (size_t i = 0; i < acc[0].size(); ++i)
        expected[static_cast<size_t>(s)].push_back(
            acc[0][i].defined() ? (acc[0][i] + acc[1][i]) * 0.5f : at::Tensor());
    }
  }
  std::vector<std::vector<std::vector<at::Tensor>>> got(2);  // [rank][step][param]
  std::vector<double> share(2);
  const auto init = make_params();
  const auto errors = on_two_threads([&](int r, train::Communicator& comm) {
    auto ps = copies(init);
    train::GradientReducer reducer(comm, ps, 1024);
    for (int s = 0; s < kSteps; ++s) {
      for (auto& p : ps)
        if (p.grad().defined()) p.mutable_grad().zero_();
      for (int a = 0; a < kMicro; ++a) {
        if (a + 1 == kMicro) reducer.arm();
        loss(ps, r, s, a).backward();
      }
      reducer.finish("the test's step " + std::to_string(s));
      std::vector<at::Tensor> g;
      for (auto& p : ps) g.push_back(p.grad().defined() ? p.grad().clone() : at::Tensor());
      got[static_cast<size_t>(r)].push_back(g);
    }
    share[static_cast<size_t>(r)] = reducer.overlapped_share();
  });
  ASSERT_EQ(errors, std::vector<std::string>(2, "")) << errors[0] << " / " << errors[1];
  for (int r = 0; r < 2; ++r)
    for (int s = 0; s < kSteps; ++s)
      for (size_t i = 0; i < expected[0].size(); ++i) {
        const auto& e = expected[static_cast<size_t>(s)][i];
        const auto& g = got[static_cast<size_t>(r)][static_cast<size_t>(s)][i];
        ASSERT_EQ(g.defined(), e.defined()) << "rank " << r << " step " << s << " param " << i;
        if (!e.defined()) continue;
        EXPECT_EQ(g.sizes(), e.sizes());
        EXPECT_EQ((g - e).abs().max().item<float>(), 0.0f)
            << "rank " << r << " step " << s << " param " << i;
      }
  // The last layer's bucket (reverse order) started before the pass ended: something overlapped.
  EXPECT_GT(share[0], 0.0);
  EXPECT_EQ(share[0], share[1]);
}

// A parameter left out of the buckets (no gradient in the first step) that gets one later on
// one rank only, and a frozen one whose gradient only the other rank sets: both ranks must end
// with the average, the missing side counted as zero, in closed form: with the loss
// (r + 1) |w|² on rank r, w's average is (2w + 4w) / 2 = 3w; u's is (6u + 0) / 2 = 3u (loss
// 3 |u|² on rank 0 only); the frozen f's is (0 + 5) / 2 = 2.5. Before the ranks agreed on the
// late set, rank 0 waited alone in a reduction until the timeout.
TEST(GradientReducer, ALateGradientOnOneRankIsAveragedOnBoth) {
  std::vector<std::vector<at::Tensor>> got(2);  // [rank] -> w, u, f gradients after step 1
  at::manual_seed(5);
  const std::vector<at::Tensor> init{at::randn({6}).set_requires_grad(true),
                                     at::randn({4}).set_requires_grad(true), at::randn({3})};
  const auto errors = on_two_threads([&](int r, train::Communicator& comm) {
    auto ps = copies(init);
    train::GradientReducer reducer(comm, ps, 1024);
    for (int s = 0; s < 2; ++s) {
      for (auto& p : ps)
        if (p.grad().defined()) p.mutable_grad().zero_();
      reducer.arm();
      auto loss = (ps[0] * ps[0]).sum() * (r + 1.0);
      if (s == 1 && r == 0) loss = loss + (ps[1] * ps[1]).sum() * 3.0;
      loss.backward();
      if (s == 1 && r == 1) ps[2].mutable_grad() = at::full({3}, 5.0f);
      reducer.finish("the test's step " + std::to_string(s));
    }
    for (auto& p : ps) got[static_cast<size_t>(r)].push_back(p.grad());
    // The expected values, from the parameters (the same on both ranks: one seed).
    got[static_cast<size_t>(r)].push_back(ps[0].detach() * 3);
    got[static_cast<size_t>(r)].push_back(ps[1].detach() * 3);
  });
  ASSERT_EQ(errors, std::vector<std::string>(2, "")) << errors[0] << " / " << errors[1];
  for (int r = 0; r < 2; ++r) {
    SCOPED_TRACE("rank " + std::to_string(r));
    const auto& g = got[static_cast<size_t>(r)];
    ASSERT_TRUE(g[0].defined() && g[1].defined() && g[2].defined());
    EXPECT_TRUE(torch::allclose(g[0], g[3], 1e-6, 1e-6));
    EXPECT_TRUE(torch::allclose(g[1], g[4], 1e-6, 1e-6));
    EXPECT_TRUE(torch::allclose(g[2], at::full({3}, 2.5f)));
  }
}

// NCCL asked of a build without it is refused before any socket opens, naming the way out.
TEST(Communicator, NcclWithoutItInTheBuildIsAnError) {
  if (train::Communicator::has_nccl()) GTEST_SKIP() << "this build has NCCL";
  Launch l;
  const auto e =
      test::error_of([&] { train::Communicator c(l, 30, train::Communicator::Backend::Nccl); });
  EXPECT_NE(e.find("--dist-backend nccl: this build has no NCCL"), std::string::npos) << e;
  EXPECT_NE(e.find("-DTorch_DIR"), std::string::npos) << e;
}

// All ranks learn of a mismatch together: the differing rank names the fact and both values,
// rank 0 names the fact another rank got wrong; facts alike pass.
TEST(Communicator, RequireAgreementFailsOnEveryRank) {
  const auto errors = on_two_threads([&](int r, train::Communicator& comm) {
    comm.require_agreement({{"the alpha", 7}, {"the beta", 9}}, "the test's first check");
    comm.require_agreement({{"the alpha", 7}, {"the beta", r == 0 ? 9 : 10}},
                           "the test's second check");
  });
  EXPECT_NE(errors[1].find("rank 1 of 2"), std::string::npos) << errors[1];
  EXPECT_NE(errors[1].find("the test's second check failed: the beta is 10 here but 9 on rank 0"),
            std::string::npos)
      << errors[1];
  EXPECT_EQ(errors[1].find("the alpha"), std::string::npos) << errors[1];
  EXPECT_NE(errors[0].find("rank 0 of 2"), std::string::npos) << errors[0];
  EXPECT_NE(errors[0].find("1 rank differs from rank 0 in the beta"), std::string::npos)
      << errors[0];
}

const std::string& tiny_data() {
  static const std::string dir = test::write_tiny_dataset(tmpdir("data"));
  return dir;
}

// A training config file: tiny model, batch 8, `steps` steps, a checkpoint every 4.
std::string config_file(const std::string& name, int64_t steps, int64_t stop_after = 0) {
  train::TrainConfig c;
  c.model = test::tiny_config(model::Variant::ImageCodebook);
  c.steps = steps;
  c.batch = 8;
  c.grasps_per_item = 4;
  c.lr = 3e-3;
  c.warmup = 3;
  c.val_every = 5;
  c.val_batches = 2;
  c.ckpt_every = 4;
  c.log_every = 1;
  c.loader_threads = 1;
  c.stop_after = stop_after;
  static const std::string dir = tmpdir("configs");
  const auto path = dir + "/" + name + ".json";
  std::ofstream(path) << c.to_json().dump(2);
  return path;
}

std::string cli() {
  return "HGF_THREADS=1 exec '" + std::string(HGF_CLI_PATH) + "' ";
}

std::string train_args(const std::string& config, const std::string& out) {
  return "train --config '" + config + "' --data '" + tiny_data() + "' --out '" + out +
         "' --dist-timeout 30";
}

// Two ranks started with torchrun's variables set by hand, rank r running `hograspflow ARGS(r)`,
// their output to LOG_STEM.rank<r>.log.
std::vector<std::unique_ptr<Child>> start_two_ranks(const std::function<std::string(int)>& args,
                                                    const std::string& log_stem) {
  const int port = free_port();
  std::vector<std::unique_ptr<Child>> ranks;
  for (int r = 0; r < 2; ++r)
    ranks.push_back(std::make_unique<Child>("RANK=" + std::to_string(r) +
                                                " WORLD_SIZE=2 MASTER_ADDR=127.0.0.1 MASTER_PORT=" +
                                                std::to_string(port) + " " + cli() + args(r),
                                            log_stem + ".rank" + std::to_string(r) + ".log"));
  return ranks;
}

// Two ranks with torchrun's environment (or Slurm's) set by hand; both must exit 0.
void run_two_ranks(const std::string& config, const std::string& out, bool slurm = false,
                   const std::string& extra = "") {
  const int port = free_port();
  std::vector<std::unique_ptr<Child>> ranks;
  for (int r = 0; r < 2; ++r) {
    const auto rs = std::to_string(r);
    const std::string env =
        slurm ? "SLURM_PROCID=" + rs + " SLURM_NTASKS=2 SLURM_STEP_NUM_TASKS=2 SLURM_LOCALID=" + rs
              : "RANK=" + rs + " WORLD_SIZE=2 LOCAL_RANK=" + rs;
    ranks.push_back(
        std::make_unique<Child>(env + " MASTER_ADDR=127.0.0.1 MASTER_PORT=" + std::to_string(port) +
                                    " " + cli() + train_args(config, out) + extra,
                                out + ".rank" + rs + ".log"));
  }
  for (auto& c : ranks) ASSERT_EQ(c->wait(240), 0) << c->output();
}

void run_one(const std::string& config, const std::string& out, const std::string& extra = "") {
  Child c(cli() + train_args(config, out) + extra, out + ".log");
  ASSERT_EQ(c.wait(240), 0) << c.output();
}

// The largest |a - b| over the exported weights (every tensor present in both).
double max_weight_difference(const std::string& run_a, const std::string& run_b) {
  const auto a = safetensors::read_safetensors(run_a + "/model/model.safetensors");
  const auto b = safetensors::read_safetensors(run_b + "/model/model.safetensors");
  EXPECT_EQ(a.tensors.size(), b.tensors.size());
  double worst = 0;
  for (const auto& [name, ta] : a.tensors) {
    const auto it = b.tensors.find(name);
    if (it == b.tensors.end()) {
      ADD_FAILURE() << name << " missing from " << run_b;
      continue;
    }
    EXPECT_EQ(ta.shape, it->second.shape) << name;
    EXPECT_EQ(ta.bytes.size(), it->second.bytes.size()) << name;
    if (ta.dtype != safetensors::DType::F32) continue;
    const auto* pa = reinterpret_cast<const float*>(ta.bytes.data());
    const auto* pb = reinterpret_cast<const float*>(it->second.bytes.data());
    for (size_t i = 0; i < ta.bytes.size() / 4; ++i)
      worst = std::max(worst, static_cast<double>(std::abs(pa[i] - pb[i])));
  }
  return worst;
}

// The step and validation lines of a run's train_log.jsonl, by event and step.
std::map<std::pair<std::string, int64_t>, nlohmann::json> log_lines(const std::string& run) {
  std::map<std::pair<std::string, int64_t>, nlohmann::json> out;
  std::ifstream log(run + "/train_log.jsonl");
  for (std::string line; std::getline(log, line);) {
    const auto j = nlohmann::json::parse(line);
    const std::string ev = j.value("event", "");
    if (ev == "step" || ev == "val") out[{ev, j["step"].get<int64_t>()}] = j;
  }
  return out;
}

// Each step's losses and gradient norm, and each validation, as the reference logged them.
void expect_same_curves(const std::string& ref, const std::string& run) {
  const auto a = log_lines(ref), b = log_lines(run);
  ASSERT_GE(a.size(), 12u) << ref;  // 12 steps and 3 validations
  EXPECT_EQ(a.size(), b.size());
  for (const auto& [key, ja] : a) {
    const auto it = b.find(key);
    if (it == b.end()) {
      ADD_FAILURE() << key.first << " " << key.second << " missing from " << run;
      continue;
    }
    for (const char* k : {"loss", "cls", "contact", "gen", "grad_norm", "lr"}) {
      if (!ja.contains(k)) continue;
      const double x = ja[k].get<double>(), y = it->second[k].get<double>();
      // The reduced loss is a sum over ranks of per-rank means: the order of additions
      // differs from the one process's, so equal to rounding, not bit for bit.
      EXPECT_NEAR(x, y, 1e-6 * std::max(1.0, std::abs(x)))
          << key.first << " " << key.second << " " << k;
    }
  }
}

// The single-process reference every data-parallel run is compared with: 12 steps, each batch
// in the two parts two ranks would take.
const std::string& reference_run() {
  static const std::string out = [] {
    const auto d = tmpdir("one_process");
    run_one(config_file("c12", 12), d, " --accumulate 2");
    return d;
  }();
  return out;
}

TEST(DataParallel, TwoRanksEqualOneProcessOverTheSameGlobalBatch) {
  const auto two = tmpdir("two_ranks");
  run_two_ranks(config_file("c12", 12), two);
  // Bit for bit: each part's gradient is computed alone in both runs, and the two-term sum
  // g0 + g1 then halved is the same rounding whichever rank adds first.
  const double diff = max_weight_difference(reference_run(), two);
  std::cout << "max |w(2 ranks) - w(1 process, accumulate 2)| = " << diff << "\n";
  EXPECT_EQ(diff, 0.0);
  expect_same_curves(reference_run(), two);
  // The runs are not trivially equal: one process over the whole batch at once (one part)
  // draws other noise and grasps, and ends elsewhere.
  const auto whole = tmpdir("one_part");
  run_one(config_file("c12", 12), whole);
  EXPECT_GT(max_weight_difference(reference_run(), whole), 1e-4);
  // Rank 0 alone logged: every step once, with the all-reduce time; validation reduced.
  std::ifstream log(two + "/train_log.jsonl");
  int steps = 0, vals = 0;
  for (std::string line; std::getline(log, line);) {
    const auto j = nlohmann::json::parse(line);
    if (j["event"] == "step") {
      ++steps;
      EXPECT_TRUE(j.contains("allreduce_s_per_step")) << line;
      // Overlapped (the default); the tiny model's gradients are one bucket, which cannot
      // start before the last gradient is in.
      EXPECT_EQ(j.value("allreduce_started_in_backward", -1.0), 0.0) << line;
    }
    vals += j["event"] == "val";
  }
  EXPECT_EQ(steps, 12);
  EXPECT_EQ(vals, 3);  // after steps 5, 10 and the last
}

// The all-reduce after the backward pass (--allreduce after) trains the same weights as the
// overlapped default, bit for bit, also when each rank accumulates two micro-batches (the hooks
// then add this pass's gradient to the first one's, as autograd does).
TEST(DataParallel, EitherAllReduceScheduleTrainsTheSameWeights) {
  const auto after = tmpdir("after");
  run_two_ranks(config_file("c12", 12), after, false, " --allreduce after");
  EXPECT_EQ(max_weight_difference(reference_run(), after), 0.0);
  // 16 KiB buckets: several, most of them started while the pass still runs.
  const auto overlap2 = tmpdir("overlap_acc2"), after2 = tmpdir("after_acc2");
  run_two_ranks(config_file("c12", 12), overlap2, false, " --accumulate 2 --bucket-mb 0.016");
  run_two_ranks(config_file("c12", 12), after2, false,
                " --accumulate 2 --bucket-mb 0.016 --allreduce after");
  EXPECT_EQ(max_weight_difference(after2, overlap2), 0.0);
  for (const auto& [key, j] : log_lines(overlap2)) {
    if (key.first == "step" && key.second > 0) {  // from step 1, once unused parameters are out
      EXPECT_GT(j.value("allreduce_started_in_backward", 0.0), 0.5) << j.dump();
    }
  }
  // Not trivially equal: the same 4 parts summed in another order (one process, accumulate 4)
  // round differently, and AdamW carries that on (about 1e-4 after 12 steps).
  const auto four = tmpdir("one_process_4");
  run_one(config_file("c12", 12), four, " --accumulate 4");
  const double d = max_weight_difference(four, overlap2);
  EXPECT_GT(d, 0.0);
  EXPECT_LT(d, 1e-3);
}

TEST(DataParallel, SlurmLaunchEqualsOneProcess) {
  const auto out = tmpdir("slurm");
  run_two_ranks(config_file("c12", 12), out, true);
  EXPECT_EQ(max_weight_difference(reference_run(), out), 0.0);
}

TEST(DataParallel, TorchrunLaunchEqualsOneProcess) {
  const auto out = tmpdir("torchrun");
  const int port = free_port();
  Child c(
      "HGF_THREADS=1 exec /usr/bin/python3 -m torch.distributed.run --no_python "
      "--redirects 2 --tee 2 --nnodes 1 --nproc_per_node 2 --master_addr 127.0.0.1 "
      "--master_port " +
          std::to_string(port) + " '" + HGF_CLI_PATH + "' " +
          train_args(config_file("c12", 12), out),
      out + ".log");
  ASSERT_EQ(c.wait(300), 0) << c.output()
                            << "\n(torchrun is Debian's python3-torch; scripts/setup installs it)";
  EXPECT_EQ(max_weight_difference(reference_run(), out), 0.0);
}

TEST(DataParallel, ResumedTwoRankRunEqualsTheUninterruptedOne) {
  const auto out = tmpdir("resumed");
  run_two_ranks(config_file("c12_pause", 12, 6), out);  // pauses after 6 steps (checkpoint)
  ASSERT_FALSE(sfs::exists(out + "/model"));
  ASSERT_TRUE(sfs::exists(out + "/ckpt-6/state.json"));
  // Resuming with another split of the step (one process, one part) is refused by name.
  {
    Child c(cli() + train_args(config_file("c12", 12), out), out + ".wrong.log");
    EXPECT_EQ(c.wait(120), 1);
    EXPECT_NE(c.output().find("parts"), std::string::npos) << c.output();
  }
  run_two_ranks(config_file("c12", 12), out);
  EXPECT_EQ(max_weight_difference(reference_run(), out), 0.0);
  expect_same_curves(reference_run(), out);
}

// Two ranks on a run of 100 000 steps into OUT, returned once they train together (rank 0 has
// logged steps); empty (with a test failure) if they do not within two minutes.
std::vector<std::unique_ptr<Child>> start_long_run(const std::string& out, int timeout_s) {
  const auto cfg = config_file("c_long", 100000);
  auto ranks = start_two_ranks(
      [&](int) {
        return "train --config '" + cfg + "' --data '" + tiny_data() + "' --out '" + out +
               "' --dist-timeout " + std::to_string(timeout_s);
      },
      out);
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  for (;;) {
    std::ifstream log(out + "/train_log.jsonl");
    int lines = 0;
    for (std::string l; std::getline(log, l);) ++lines;
    if (lines >= 3) return ranks;
    if (std::chrono::steady_clock::now() > until) {
      ADD_FAILURE() << "the ranks did not start training: " << ranks[0]->output();
      for (auto& c : ranks) c->wait(0);  // killed
      return {};
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

TEST(DataParallel, AKilledRankMakesTheOtherFailWithinTheTimeout) {
  const auto out = tmpdir("killed");
  auto ranks = start_long_run(out, 120);
  ASSERT_EQ(ranks.size(), 2u);
  ::kill(ranks[1]->pid, SIGKILL);
  ranks[1]->wait(10);
  const auto t0 = std::chrono::steady_clock::now();
  const int rc = ranks[0]->wait(60);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(rc, 1) << ranks[0]->output();  // a clear error, not a hang (-1) or a crash (>128)
  // Far inside the 120 s timeout: the closed socket is noticed at once (measured < 2 s), the
  // bound only leaves room for a loaded machine.
  EXPECT_LT(took, 20.0);
  const auto text = ranks[0]->output();
  EXPECT_NE(text.find("rank 0 of 2"), std::string::npos) << text;
  EXPECT_NE(text.find("another rank stopped"), std::string::npos) << text;
}

// A signal reaching one rank stops both after the same step, with its checkpoint written.
void interrupt_one_rank(int sig, const std::string& folder) {
  const auto out = tmpdir(folder);
  auto ranks = start_long_run(out, 20);
  ASSERT_EQ(ranks.size(), 2u);
  ::kill(ranks[1]->pid, sig);
  std::string step_of[2];
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(ranks[static_cast<size_t>(r)]->wait(60), 1)
        << ranks[static_cast<size_t>(r)]->output();
    const auto text = ranks[static_cast<size_t>(r)]->output();
    const auto at = text.find("interrupted at step ");
    ASSERT_NE(at, std::string::npos) << text;
    step_of[r] = text.substr(at + 20, text.find(';', at) - at - 20);
  }
  EXPECT_EQ(step_of[0], step_of[1]);
  std::ifstream latest(out + "/latest");
  std::string name;
  latest >> name;
  EXPECT_EQ(name, "ckpt-" + step_of[0]);
}

// Ctrl-C (SIGINT) in one rank's terminal.
TEST(DataParallel, AnInterruptOnOneRankStopsAllAtTheSameStep) {
  interrupt_one_rank(SIGINT, "interrupted");
}

// SIGTERM: what Slurm sends before a preemption or the time limit, and torchrun's agent on
// shutdown.
TEST(DataParallel, ATerminationOnOneRankStopsAllAtTheSameStepWithACheckpoint) {
  interrupt_one_rank(SIGTERM, "terminated");
}

// A rank whose peer never starts gives up after the timeout, naming the rendezvous.
TEST(DataParallel, AMissingRankIsAnErrorAfterTheTimeout) {
  const auto out = tmpdir("alone");
  Child c("RANK=0 WORLD_SIZE=2 MASTER_ADDR=127.0.0.1 MASTER_PORT=" + std::to_string(free_port()) +
              " " + cli() + "train --config '" + config_file("c12", 12) + "' --data '" +
              tiny_data() + "' --out '" + out + "' --dist-timeout 3",
          out + ".log");
  EXPECT_EQ(c.wait(60), 1) << c.output();
  EXPECT_NE(c.output().find("ranks must start"), std::string::npos) << c.output();
}

// A rank started with another config file (here another learning rate) stops both ranks at
// once, each saying what differs, before any step is trained.
TEST(DataParallel, RanksStartedWithDifferentConfigsBothRefuse) {
  const auto out = tmpdir("mismatch");
  const auto other = tmpdir("configs") + "/c12_lr.json";
  {
    auto j = nlohmann::json::parse(std::ifstream(config_file("c12", 12)));
    j["lr"] = 1e-3;
    std::ofstream(other) << j.dump(2);
  }
  auto ranks = start_two_ranks(
      [&](int r) { return train_args(r == 0 ? config_file("c12", 12) : other, out); }, out);
  for (int r = 0; r < 2; ++r)
    EXPECT_EQ(ranks[static_cast<size_t>(r)]->wait(120), 1)
        << ranks[static_cast<size_t>(r)]->output();
  const auto r0 = ranks[0]->output(), r1 = ranks[1]->output();
  EXPECT_NE(r1.find("rank 1 of 2"), std::string::npos) << r1;
  EXPECT_NE(r1.find("the training config (digest of its JSON) is "), std::string::npos) << r1;
  EXPECT_NE(r0.find("1 rank differs from rank 0 in the training config"), std::string::npos) << r0;
  EXPECT_FALSE(sfs::exists(out + "/train_log.jsonl"));
}

// The loader's speed settings are per host: ranks may differ in them (they are left out of the
// agreement) and the run is still the one-process run, bit for bit.
TEST(DataParallel, RanksMayDifferInLoaderSpeedSettings) {
  const auto out = tmpdir("loader_threads");
  const auto other = tmpdir("configs") + "/c12_threads.json";
  {
    auto j = nlohmann::json::parse(std::ifstream(config_file("c12", 12)));
    j["loader_threads"] = 2;
    j["prefetch"] = 1;
    std::ofstream(other) << j.dump(2);
  }
  auto ranks = start_two_ranks(
      [&](int r) { return train_args(r == 0 ? config_file("c12", 12) : other, out); }, out);
  for (auto& c : ranks) ASSERT_EQ(c->wait(240), 0) << c->output();
  EXPECT_EQ(max_weight_difference(reference_run(), out), 0.0);
}

// A rank that cannot resume (its copy of the run folder names a checkpoint it does not hold)
// stops the other at once, each saying why, instead of leaving it to the collective timeout.
TEST(DataParallel, ARankThatCannotResumeStopsTheOtherAtOnce) {
  const auto good = tmpdir("resume_good"), stale = tmpdir("resume_stale");
  sfs::create_directories(stale);
  std::ofstream(stale + "/latest") << "ckpt-99\n";
  auto ranks = start_two_ranks(
      [&](int r) {
        return "train --config '" + config_file("c12", 12) + "' --data '" + tiny_data() +
               "' --out '" + (r == 0 ? good : stale) + "' --dist-timeout 120";
      },
      good);
  const auto t0 = std::chrono::steady_clock::now();
  for (auto& c : ranks) EXPECT_EQ(c->wait(100), 1) << c->output();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 60.0);
  EXPECT_NE(ranks[1]->output().find("ckpt-99: checkpoint is incomplete"), std::string::npos)
      << ranks[1]->output();
  EXPECT_NE(ranks[0]->output().find("1 other rank failed while preparing the run"),
            std::string::npos)
      << ranks[0]->output();
}

}  // namespace
}  // namespace hgf
