#include "core/launch.hpp"

#include <cstdlib>

#include "core/error.hpp"

namespace hgf {

namespace {

// A decimal integer in [lo, hi], digits only (no sign, spaces, exponent or fraction): a
// launcher never writes anything else, so anything else is a mistake worth naming.
int parse_int(const char* name, const char* text, long lo, long hi) {
  const std::string s = text;
  bool ok = !s.empty() && s.size() <= 9;
  for (char c : s) ok = ok && c >= '0' && c <= '9';
  const long v = ok ? std::strtol(s.c_str(), nullptr, 10) : -1;
  check(ok && v >= lo && v <= hi, std::string("environment variable ") + name,
        "must be an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got '" +
            s + "'");
  return static_cast<int>(v);
}

}  // namespace

std::string Launch::describe() const {
  if (!distributed()) return "a single process";
  return "rank " + std::to_string(rank) + " of " + std::to_string(world) + " (" + launcher +
         ", store " + master_addr + ":" + std::to_string(master_port) + ")";
}

Launch launch_from_env(const std::function<const char*(const char*)>& env_in, bool rendezvous) {
  const auto env = [&](const char* k) -> const char* {
    const char* v = env_in ? env_in(k) : std::getenv(k);
    return v && *v ? v : nullptr;  // an empty variable counts as unset, as in torchrun
  };
  Launch l;
  const char *rank_var, *world_var, *local_var;
  if (env("WORLD_SIZE") || env("RANK")) {
    l.launcher = "torchrun";
    rank_var = "RANK", world_var = "WORLD_SIZE", local_var = "LOCAL_RANK";
  } else if (env("SLURM_STEP_NUM_TASKS")) {
    // srun sets SLURM_STEP_NUM_TASKS for the tasks of a job step. SLURM_NTASKS and
    // SLURM_PROCID alone are not a launch: an sbatch or salloc shell has them too (PROCID 0 of
    // NTASKS), and a plain `hograspflow train` typed there is one process, not rank 0 of N
    // waiting forever for the others.
    l.launcher = "slurm";
    rank_var = "SLURM_PROCID", world_var = "SLURM_STEP_NUM_TASKS", local_var = "SLURM_LOCALID";
  } else {
    return l;
  }
  for (const char* v : {rank_var, world_var})
    check(env(v) != nullptr, std::string("environment variable ") + v,
          std::string("is not set, but ") + (v == rank_var ? world_var : rank_var) + " is: a " +
              l.launcher + " launch needs both (unset both for a single process)");
  l.world = parse_int(world_var, env(world_var), 1, kMaxWorld);
  l.rank = parse_int(rank_var, env(rank_var), 0, l.world - 1);
  l.local_rank = env(local_var) ? parse_int(local_var, env(local_var), 0, l.world - 1) : 0;
  if (!l.distributed() || !rendezvous) return l;
  for (const char* v : {"MASTER_ADDR", "MASTER_PORT"})
    check(env(v) != nullptr, std::string("environment variable ") + v,
          "is not set: a " + std::to_string(l.world) + "-process " + l.launcher +
              " launch needs the rendezvous address (rank 0's host and a free port; "
              "docs/training.md, \"Training on GPUs and clusters\")");
  l.master_addr = env("MASTER_ADDR");
  l.master_port = parse_int("MASTER_PORT", env("MASTER_PORT"), 1, 65535);
  if (const char* a = env("TORCHELASTIC_USE_AGENT_STORE"); a && std::string(a) == "True") {
    l.agent_store = true;
    const char* attempt = env("TORCHELASTIC_RESTART_COUNT");
    l.store_prefix =
        std::string("/worker/attempt_") +
        std::to_string(attempt ? parse_int("TORCHELASTIC_RESTART_COUNT", attempt, 0, 1000000) : 0);
  }
  return l;
}

}  // namespace hgf
