// Where this process sits in a multi-process job, as its launcher says in the environment:
// torchrun's contract (RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR, MASTER_PORT) or Slurm's
// (SLURM_PROCID, SLURM_STEP_NUM_TASKS, SLURM_LOCALID of an srun step, with MASTER_ADDR /
// MASTER_PORT set by the batch script, docs/training.md). Read once, strictly: a variable that is
// set must be well formed, and a half-set contract (RANK without WORLD_SIZE) is an error naming the
// missing variable, never a silent single-process run.
#pragma once

#include <functional>
#include <string>

namespace hgf {

struct Launch {
  int rank = 0, world = 1, local_rank = 0;
  std::string launcher = "none";  // "none" | "torchrun" | "slurm"
  // The rendezvous store's address (world > 1): rank 0 hosts it at MASTER_ADDR:MASTER_PORT,
  // except under torchrun, whose agent already hosts one there (TORCHELASTIC_USE_AGENT_STORE):
  // then every rank is a client and keys live under `store_prefix` (what PyTorch's own env://
  // rendezvous does, torch/distributed/rendezvous.py).
  std::string master_addr;
  int master_port = 0;
  bool agent_store = false;
  std::string store_prefix;
  bool distributed() const { return world > 1; }
  // "rank 1 of 2 (torchrun, store 127.0.0.1:29500)" or "a single process".
  std::string describe() const;
};

// The largest world size accepted (a sanity bound on WORLD_SIZE / SLURM_STEP_NUM_TASKS).
inline constexpr int kMaxWorld = 65536;

// Reads the launcher's variables through `env` (std::getenv by default; tests pass a map).
// Precedence: WORLD_SIZE/RANK (torchrun, also set by hand), else an srun step's
// SLURM_STEP_NUM_TASKS/SLURM_PROCID, else a single process (also in an sbatch or salloc shell,
// which has SLURM_NTASKS and SLURM_PROCID but is no step of several tasks). Throws hgf::Error
// naming the variable on any malformed value.
// `rendezvous`: whether the caller meets the other ranks (train does: MASTER_ADDR/MASTER_PORT are
// required for a world > 1); synth and label-hograspnet only need their rank and world.
Launch launch_from_env(const std::function<const char*(const char*)>& env = {},
                       bool rendezvous = true);

}  // namespace hgf
