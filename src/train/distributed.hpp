// Collective operations among the ranks of a data-parallel run, over PyTorch's own distributed
// engine: c10d's TCPStore for the rendezvous, ProcessGroupGloo for the reductions of CPU
// tensors and ProcessGroupNCCL for CUDA ones where the build has it (the engine torchrun and
// Slurm users already run). This file's .cpp is the only one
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
  // What reduces the gradients: Gloo (CPU tensors, and CUDA ones by copying) or NCCL (CUDA
  // tensors, GPU to GPU; only in builds with HGF_WITH_NCCL). Everything else (losses, the
  // start-up checks, barriers: CPU tensors) always goes over Gloo.
  enum class Backend { Gloo, Nccl };
  static bool has_nccl();  // this build can make an NCCL group
  // World 1: a communicator of one, whose operations return at once (no sockets). Otherwise
  // joins the rendezvous at launch.master_addr:master_port (rank 0 hosts the store unless
  // torchrun's agent does) and builds a Gloo group; `timeout_s` bounds the rendezvous and every
  // collective, so a rank that died or hangs makes the others fail within it, never hang.
  // Gloo binds to GLOO_SOCKET_IFNAME when set, to loopback when the store is on loopback, and
  // otherwise to the address this host's name resolves to.
  // `backend` Nccl in a build without it is an error naming the way to get it.
  Communicator(const Launch& launch, double timeout_s, Backend backend = Backend::Gloo);
  ~Communicator();
  Communicator(const Communicator&) = delete;
  Communicator& operator=(const Communicator&) = delete;

  int rank() const { return launch_.rank; }
  int world() const { return launch_.world; }
  const Launch& launch() const { return launch_; }
  double timeout_s() const { return timeout_s_; }
  Backend backend() const { return backend_; }

  // In place, the element-wise sum over ranks (contiguous CPU tensors, the same shapes and
  // dtypes on every rank, in the same order). `what` names the operation in errors.
  void all_reduce_sum(std::vector<at::Tensor>& tensors, const std::string& what);
  // In place, every rank's tensors become rank `root`'s.
  void broadcast(std::vector<at::Tensor>& tensors, int root, const std::string& what);
  // Averages the .grad() of `params` over ranks (a parameter without a gradient is skipped; the
  // set must be the same on every rank). The gradients travel as flat buckets of at most
  // `bucket_bytes`, reduced concurrently and copied back, once the backward pass has ended
  // (GradientReducer overlaps them with it). Returns the seconds spent from the first bucket's
  // send to the last copy.
  double average_gradients(const std::vector<at::Tensor>& params, int64_t bucket_bytes,
                           const std::string& what);

  // Starts the in-place sum over ranks of one contiguous tensor and returns at once (the
  // tensor must not be touched until then); wait_started() finishes every one started, in
  // order. Ranks must start the same reductions in the same order.
  void start_all_reduce_sum(const at::Tensor& tensor);
  void wait_started(const std::string& what);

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
  Backend backend_;
  std::unique_ptr<Impl> impl_;
};

// Averages the gradients over ranks while the backward pass runs, as PyTorch's DDP does: a hook
// on each trained parameter copies its gradient into a flat bucket (buckets of at most
// `bucket_bytes`, in reverse parameter order, roughly the order backward produces them), and a
// bucket's all-reduce starts as soon as all of its gradients are in, so the sends of the late
// layers run while the early layers' gradients are computed. Buckets start strictly in order,
// so every rank issues the same reductions in the same sequence whatever order the hooks fire
// in. The values are those of Communicator::average_gradients: each slot holds what the
// accumulated .grad() will hold (the earlier micro-batches' sum plus this pass's gradient, the
// addition autograd itself makes), summed over ranks and divided by the world size.
// Parameters that get no gradient in the first step on any rank are left out of the buckets
// from then on (DDP's find_unused_parameters, decided once and agreed over ranks); one that gets
// a gradient later, or one that did not require gradients when the reducer was made, is averaged
// after the pass; the ranks agree first on which of those have one, and a rank without a
// gradient for such a parameter contributes zeros (it then holds the average too). A parameter
// in the buckets must still get a gradient on every rank or on none in each step (as for
// average_gradients): a rank without one contributes zeros but leaves its .grad() undefined.
// The parameters must be on one device.
class GradientReducer {
 public:
  GradientReducer(Communicator& comm, const std::vector<at::Tensor>& params, int64_t bucket_bytes);
  ~GradientReducer();  // removes the hooks
  GradientReducer(const GradientReducer&) = delete;
  GradientReducer& operator=(const GradientReducer&) = delete;

  // The next backward pass is the step's last (its gradients are the step's): its hooks fill
  // the buckets. Passes run while not armed (earlier micro-batches) only accumulate .grad().
  void arm();
  // After the armed pass: starts the buckets the pass did not complete, waits for all, and
  // writes the averages into .grad(). Returns the seconds it took (the communication the
  // backward pass did not hide). `what` names the step in errors.
  double finish(const std::string& what);
  // Of the bytes reduced by the last finish(), the share whose all-reduce started while other
  // gradients of the pass were still to come, so that it ran under the rest of the pass (0
  // before any step, and with a single bucket).
  double overlapped_share() const { return overlapped_share_; }

 private:
  struct Bucket;
  void build(const std::vector<bool>& include);
  void on_gradient(size_t i, const at::Tensor& g);
  void start_ready_buckets();
  Communicator& comm_;
  std::vector<at::Tensor> params_;    // the parameters that require gradients
  std::vector<at::Tensor> unhooked_;  // the others (averaged after the pass if they get some)
  std::vector<unsigned> hooks_;       // one per entry of params_
  std::vector<int> bucket_of_;        // -1: left out of the buckets
  std::vector<int64_t> offset_of_;    // in its bucket's flat tensor
  std::vector<bool> seen_;            // its gradient arrived during the armed pass
  std::vector<std::unique_ptr<Bucket>> buckets_;
  int64_t bucket_bytes_;
  size_t next_ = 0;          // the first bucket not yet started
  size_t awaited_ = 0;       // bucketed gradients of the armed pass not yet in
  int64_t early_numel_ = 0;  // elements of the buckets started while some were awaited
  bool armed_ = false, pruned_ = false;
  double overlapped_share_ = 0;
};

}  // namespace hgf::train
