// core/launch: the launcher contracts read from a given environment (torchrun's, Slurm's, none),
// and every malformed or half-set contract refused with the variable named.
#include "core/launch.hpp"

#include <gtest/gtest.h>

#include <map>
#include <string>

#include "core/error.hpp"

namespace hgf {
namespace {

Launch read(const std::map<std::string, std::string>& vars) {
  return launch_from_env([&](const char* k) -> const char* {
    const auto it = vars.find(k);
    return it == vars.end() ? nullptr : it->second.c_str();
  });
}

// The error of reading `vars`, or "" when it was accepted.
std::string error_of(const std::map<std::string, std::string>& vars) {
  try {
    read(vars);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Launch, NoLauncherIsOneProcess) {
  const auto l = read({{"PATH", "/bin"}, {"MASTER_PORT", "29500"}});
  EXPECT_EQ(l.world, 1);
  EXPECT_EQ(l.rank, 0);
  EXPECT_EQ(l.launcher, "none");
  EXPECT_FALSE(l.distributed());
  EXPECT_EQ(l.describe(), "a single process");
  // Empty variables count as unset, as torchrun treats them.
  EXPECT_FALSE(read({{"RANK", ""}, {"WORLD_SIZE", ""}}).distributed());
}

TEST(Launch, TorchrunContract) {
  const auto l = read({{"RANK", "3"},
                       {"WORLD_SIZE", "4"},
                       {"LOCAL_RANK", "1"},
                       {"MASTER_ADDR", "10.0.0.2"},
                       {"MASTER_PORT", "29500"},
                       {"SLURM_PROCID", "0"},  // torchrun's variables win over Slurm's
                       {"SLURM_NTASKS", "1"}});
  EXPECT_EQ(l.launcher, "torchrun");
  EXPECT_EQ(l.rank, 3);
  EXPECT_EQ(l.world, 4);
  EXPECT_EQ(l.local_rank, 1);
  EXPECT_EQ(l.master_addr, "10.0.0.2");
  EXPECT_EQ(l.master_port, 29500);
  EXPECT_FALSE(l.agent_store);
  EXPECT_EQ(l.describe(), "rank 3 of 4 (torchrun, store 10.0.0.2:29500)");
  // Under torchrun's agent every rank is a client of the agent's store, keys under the
  // attempt's prefix (PyTorch's env:// rendezvous does the same).
  const auto a = read({{"RANK", "0"},
                       {"WORLD_SIZE", "2"},
                       {"MASTER_ADDR", "127.0.0.1"},
                       {"MASTER_PORT", "29400"},
                       {"TORCHELASTIC_USE_AGENT_STORE", "True"},
                       {"TORCHELASTIC_RESTART_COUNT", "2"}});
  EXPECT_TRUE(a.agent_store);
  EXPECT_EQ(a.store_prefix, "/worker/attempt_2");
  // World 1 needs no rendezvous address.
  EXPECT_FALSE(read({{"RANK", "0"}, {"WORLD_SIZE", "1"}}).distributed());
}

TEST(Launch, SlurmContract) {
  const auto l = read({{"SLURM_PROCID", "5"},
                       {"SLURM_NTASKS", "8"},
                       {"SLURM_STEP_NUM_TASKS", "8"},
                       {"SLURM_LOCALID", "1"},
                       {"MASTER_ADDR", "node01"},
                       {"MASTER_PORT", "12345"}});
  EXPECT_EQ(l.launcher, "slurm");
  EXPECT_EQ(l.rank, 5);
  EXPECT_EQ(l.world, 8);
  EXPECT_EQ(l.local_rank, 1);
  EXPECT_EQ(l.master_addr, "node01");
  // The step's task count is the world, not the job's (a step of 4 tasks in a job of 8).
  EXPECT_EQ(read({{"SLURM_PROCID", "1"},
                  {"SLURM_NTASKS", "8"},
                  {"SLURM_STEP_NUM_TASKS", "4"},
                  {"MASTER_ADDR", "node01"},
                  {"MASTER_PORT", "12345"}})
                .world,
            4);
  // An sbatch or salloc shell (job variables, no srun step) is one process: a plain
  // `hograspflow train` typed there must not wait for 7 ranks that will never come.
  const auto shell = read({{"SLURM_PROCID", "0"}, {"SLURM_NTASKS", "8"}, {"SLURM_LOCALID", "0"}});
  EXPECT_FALSE(shell.distributed());
  EXPECT_EQ(shell.launcher, "none");
}

TEST(Launch, MalformedOrHalfSetContractsNameTheVariable) {
  const std::map<std::string, std::string> ok{
      {"RANK", "1"}, {"WORLD_SIZE", "2"}, {"MASTER_ADDR", "127.0.0.1"}, {"MASTER_PORT", "29500"}};
  ASSERT_EQ(error_of(ok), "");
  struct Case {
    std::string var, value, expect;
  };
  for (const auto& c : std::vector<Case>{{"RANK", "2", "RANK"},  // rank >= world
                                         {"RANK", "-1", "RANK"},
                                         {"RANK", "1.0", "RANK"},
                                         {"RANK", " 1", "RANK"},
                                         {"WORLD_SIZE", "0", "WORLD_SIZE"},
                                         {"WORLD_SIZE", "1e3", "WORLD_SIZE"},
                                         {"WORLD_SIZE", "99999999999", "WORLD_SIZE"},
                                         {"WORLD_SIZE", "70000", "WORLD_SIZE"},
                                         {"LOCAL_RANK", "x", "LOCAL_RANK"},
                                         {"MASTER_PORT", "0", "MASTER_PORT"},
                                         {"MASTER_PORT", "65536", "MASTER_PORT"},
                                         {"MASTER_PORT", "29500/tcp", "MASTER_PORT"}}) {
    auto vars = ok;
    vars[c.var] = c.value;
    const auto e = error_of(vars);
    EXPECT_NE(e.find("environment variable " + c.expect), std::string::npos)
        << c.var << "=" << c.value << ": " << e;
  }
  for (const char* missing : {"MASTER_ADDR", "MASTER_PORT", "WORLD_SIZE", "RANK"}) {
    auto vars = ok;
    vars.erase(missing);
    const auto e = error_of(vars);
    EXPECT_NE(e.find(std::string("environment variable ") + missing), std::string::npos)
        << missing << ": " << e;
  }
  EXPECT_NE(error_of({{"SLURM_STEP_NUM_TASKS", "2"}}).find("environment variable SLURM_PROCID"),
            std::string::npos);
  EXPECT_NE(error_of({{"SLURM_PROCID", "0"}, {"SLURM_STEP_NUM_TASKS", "2"}}).find("MASTER_ADDR"),
            std::string::npos);
  // Without a rendezvous (synth, label-hograspnet) rank and world suffice.
  const auto no_store = launch_from_env(
      [](const char* k) -> const char* {
        const std::string key = k;
        return key == "SLURM_PROCID" ? "1" : key == "SLURM_STEP_NUM_TASKS" ? "4" : nullptr;
      },
      false);
  EXPECT_EQ(no_store.rank, 1);
  EXPECT_EQ(no_store.world, 4);
  EXPECT_NE(error_of({{"SLURM_PROCID", "2"}, {"SLURM_STEP_NUM_TASKS", "2"}})
                .find("environment variable SLURM_PROCID"),
            std::string::npos);
}

}  // namespace
}  // namespace hgf
