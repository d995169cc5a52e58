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

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>

#include "core/safetensors.hpp"
#include "data/synth.hpp"
#include "support/scratch.hpp"
#include "support/tiny_model.hpp"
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

// A shell command started in the background, its output to `log`.
struct Child {
  pid_t pid = -1;
  std::string log;
  Child(const std::string& command, const std::string& log_path) : log(log_path) {
    pid = ::fork();
    if (pid == 0) {  // only exec-safe calls between fork and exec
      const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(fd, 1);
      ::dup2(fd, 2);
      ::execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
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

const std::string& tiny_data() {
  static const std::string dir = [] {
    const auto d = tmpdir("data");
    data::SynthOptions o;
    o.crop_size = 32;
    o.antipodal.num_points = 120;
    o.antipodal.approaches = 8;
    data::SynthRunOptions r;
    r.samples = 24;
    r.seed = 1;
    r.quiet = true;
    data::run_synth(d, o, r);
    return d;
  }();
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

// Two ranks with torchrun's environment (or Slurm's) set by hand; both must exit 0.
void run_two_ranks(const std::string& config, const std::string& out, bool slurm = false) {
  const int port = free_port();
  std::vector<std::unique_ptr<Child>> ranks;
  for (int r = 0; r < 2; ++r) {
    const auto rs = std::to_string(r);
    const std::string env = slurm ? "SLURM_PROCID=" + rs + " SLURM_NTASKS=2 SLURM_LOCALID=" + rs
                                  : "RANK=" + rs + " WORLD_SIZE=2 LOCAL_RANK=" + rs;
    ranks.push_back(
        std::make_unique<Child>(env + " MASTER_ADDR=127.0.0.1 MASTER_PORT=" + std::to_string(port) +
                                    " " + cli() + train_args(config, out),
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
  // Tolerance: float rounding of the summation order; measured 0 here (the two sums are the
  // same additions, and a halving commutes with rounding).
  const double diff = max_weight_difference(reference_run(), two);
  std::cout << "max |w(2 ranks) - w(1 process, accumulate 2)| = " << diff << "\n";
  EXPECT_LE(diff, 1e-6);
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
    }
    vals += j["event"] == "val";
  }
  EXPECT_EQ(steps, 12);
  EXPECT_EQ(vals, 3);  // after steps 5, 10 and the last
}

TEST(DataParallel, SlurmLaunchEqualsOneProcess) {
  const auto out = tmpdir("slurm");
  run_two_ranks(config_file("c12", 12), out, true);
  EXPECT_LE(max_weight_difference(reference_run(), out), 1e-6);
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
  EXPECT_LE(max_weight_difference(reference_run(), out), 1e-6);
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
  EXPECT_LE(max_weight_difference(reference_run(), out), 1e-6);
}

TEST(DataParallel, AKilledRankMakesTheOtherFailWithinTheTimeout) {
  const auto out = tmpdir("killed");
  const int port = free_port();
  const auto cfg = config_file("c_long", 100000);
  std::vector<std::unique_ptr<Child>> ranks;
  for (int r = 0; r < 2; ++r)
    ranks.push_back(std::make_unique<Child>(
        "RANK=" + std::to_string(r) + " WORLD_SIZE=2 MASTER_ADDR=127.0.0.1 MASTER_PORT=" +
            std::to_string(port) + " " + cli() + "train --config '" + cfg + "' --data '" +
            tiny_data() + "' --out '" + out + "' --dist-timeout 20",
        out + ".rank" + std::to_string(r) + ".log"));
  // Wait until the ranks train together (rank 0 has logged steps), then kill rank 1.
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  for (;;) {
    std::ifstream log(out + "/train_log.jsonl");
    int lines = 0;
    for (std::string l; std::getline(log, l);) ++lines;
    if (lines >= 3) break;
    ASSERT_LT(std::chrono::steady_clock::now(), until) << ranks[0]->output();
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ::kill(ranks[1]->pid, SIGKILL);
  ranks[1]->wait(10);
  const auto t0 = std::chrono::steady_clock::now();
  const int rc = ranks[0]->wait(60);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(rc, 1) << ranks[0]->output();  // a clear error, not a hang (-1) or a crash (>128)
  EXPECT_LT(took, 25.0);
  const auto text = ranks[0]->output();
  EXPECT_NE(text.find("rank 0 of 2"), std::string::npos) << text;
  EXPECT_NE(text.find("another rank stopped"), std::string::npos) << text;
}

// Ctrl-C reaching one rank stops both after the same step, with its checkpoint written.
TEST(DataParallel, AnInterruptOnOneRankStopsAllAtTheSameStep) {
  const auto out = tmpdir("interrupted");
  const int port = free_port();
  const auto cfg = config_file("c_long", 100000);
  std::vector<std::unique_ptr<Child>> ranks;
  for (int r = 0; r < 2; ++r)
    ranks.push_back(std::make_unique<Child>(
        "RANK=" + std::to_string(r) + " WORLD_SIZE=2 MASTER_ADDR=127.0.0.1 MASTER_PORT=" +
            std::to_string(port) + " " + cli() + "train --config '" + cfg + "' --data '" +
            tiny_data() + "' --out '" + out + "' --dist-timeout 20",
        out + ".rank" + std::to_string(r) + ".log"));
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  for (;;) {
    std::ifstream log(out + "/train_log.jsonl");
    int lines = 0;
    for (std::string l; std::getline(log, l);) ++lines;
    if (lines >= 3) break;
    ASSERT_LT(std::chrono::steady_clock::now(), until) << ranks[0]->output();
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ::kill(ranks[1]->pid, SIGINT);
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

}  // namespace
}  // namespace hgf
