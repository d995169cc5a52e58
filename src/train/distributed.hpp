// Collective operations among the ranks of a data-parallel run, over PyTorch's own distributed
// engine: c10d's TCPStore for the rendezvous and ProcessGroupGloo for the reductions (CPU
// tensors; the engine torchrun and Slurm users already run). This file's .cpp is the only one
// that includes c10d, whose API differs between LibTorch 1.13 and 2.x.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "core/launch.hpp"

namespace at {
class Tensor;
}

namespace hgf::train {

class Communicator {
 public:
  // World 1: a communicator of one, whose operations return at once (no sockets). Otherwise
  // joins the rendezvous at launch.master_addr:master_port (rank 0 hosts the store unless
  // torchrun's agent does) and builds a Gloo group; `timeout_s` bounds the rendezvous and every
  // collective, so a rank that died or hangs makes the others fail within it, never hang.
  // Gloo binds to GLOO_SOCKET_IFNAME when set, to loopback when the store is on loopback, and
  // otherwise to the address this host's name resolves to.
  Communicator(const Launch& launch, double timeout_s);
  ~Communicator();
  Communicator(const Communicator&) = delete;
  Communicator& operator=(const Communicator&) = delete;

  int rank() const { return launch_.rank; }
  int world() const { return launch_.world; }
  const Launch& launch() const { return launch_; }
  double timeout_s() const { return timeout_s_; }

  // In place, the element-wise sum over ranks (contiguous CPU tensors, the same shapes and
  // dtypes on every rank, in the same order). `what` names the operation in errors.
  void all_reduce_sum(std::vector<at::Tensor>& tensors, const std::string& what);
  // In place, every rank's tensors become rank `root`'s.
  void broadcast(std::vector<at::Tensor>& tensors, int root, const std::string& what);
  // Averages the .grad() of `params` over ranks (a parameter without a gradient is skipped; the
  // set must be the same on every rank). The gradients travel as flat buckets of at most
  // `bucket_bytes`, reduced concurrently and copied back, as DDP does (without overlapping the
  // backward pass). Returns the seconds spent from the first bucket's send to the last copy.
  double average_gradients(const std::vector<at::Tensor>& params, int64_t bucket_bytes,
                           const std::string& what);

  // Something every rank must have alike (a config digest, a split's size, the resume step).
  struct Fact {
    std::string name;  // for the message: "the training config (digest)", "the train split size"
    int64_t value = 0;
  };
  // Compares every rank's facts with rank 0's (a broadcast, then a sum of the mismatches, so
  // all ranks learn the outcome together and none is left waiting in a later collective). On
  // any mismatch every rank throws: a differing rank names the fact with both values, rank 0
  // and the agreeing ranks name the facts some other rank got wrong. `what` is the check's
  // name in messages. A no-op alone.
  void require_agreement(const std::vector<Fact>& facts, const std::string& what);

 private:
  struct Impl;
  Launch launch_;
  double timeout_s_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hgf::train
