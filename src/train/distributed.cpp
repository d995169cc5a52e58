#include "train/distributed.hpp"

// ProcessGroupGloo.hpp compiles its contents only with this (LibTorch's own build defines it).
#ifndef USE_C10D_GLOO
#define USE_C10D_GLOO 1
#endif
#include <torch/torch.h>
#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
// NCCL for the reductions of CUDA tensors: compiled only where CMake's check found that this
// file compiles against the LibTorch at hand with it (HGF_WITH_NCCL; CMakeLists.txt).
#ifdef HGF_WITH_NCCL
#ifndef USE_C10D_NCCL
#define USE_C10D_NCCL 1
#endif
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#endif

#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/error.hpp"

namespace hgf::train {

struct Communicator::Impl {
  c10::intrusive_ptr<c10d::Store> store;
  // Every reduction of CPU tensors (losses, facts, barriers; gradients on the CPU), and of CUDA
  // tensors without NCCL.
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
#ifdef HGF_WITH_NCCL
  c10::intrusive_ptr<c10d::ProcessGroupNCCL> nccl;  // CUDA tensors (gradients, weights)
#endif
  // Reductions started and not yet waited for (start_all_reduce_sum), with their argument
  // lists, which c10d expects to outlive the work. Work's home moved in 2.x, hence decltype.
  std::vector<std::vector<at::Tensor>> started_args;
  std::vector<decltype(std::declval<c10d::ProcessGroupGloo&>().allreduce(
      std::declval<std::vector<at::Tensor>&>()))>
      started;
  // op(group) on the group that reduces `t`: NCCL for CUDA tensors when the run has it, Gloo
  // otherwise. (Both groups' collectives return the same Work handle type.)
  template <class Op>
  auto on(const at::Tensor& t, Op op) {
#ifdef HGF_WITH_NCCL
    if (nccl && t.is_cuda()) return op(*nccl);
#endif
    (void)t;
    return op(*group);
  }
};

namespace {

bool is_loopback(const std::string& host) {
  return host == "localhost" || host.rfind("127.", 0) == 0 || host == "::1";
}

std::chrono::milliseconds to_ms(double s) {
  return std::chrono::milliseconds(static_cast<int64_t>(std::llround(s * 1000)));
}

}  // namespace

bool Communicator::has_nccl() {
#ifdef HGF_WITH_NCCL
  return true;
#else
  return false;
#endif
}

Communicator::Communicator(const Launch& launch, double timeout_s, Backend backend)
    : launch_(launch), timeout_s_(timeout_s), backend_(backend) {
  check(std::isfinite(timeout_s) && timeout_s >= 1 && timeout_s <= 86400, "--dist-timeout",
        "must be in [1, 86400] seconds, got " + format_number(timeout_s));
  check(backend != Backend::Nccl || has_nccl(), "--dist-backend nccl",
        "this build has no NCCL: build against a CUDA LibTorch whose NCCL headers CMake finds "
        "(-DTorch_DIR=..., -DHGF_WITH_NCCL=ON reports why it is off; README, \"Newer LibTorch\")");
  if (!launch.distributed()) return;
  const std::string where = launch.describe();
  impl_ = std::make_unique<Impl>();
  try {
    c10d::TCPStoreOptions o;
    o.port = static_cast<std::uint16_t>(launch.master_port);
    o.isServer = launch.rank == 0 && !launch.agent_store;
    o.numWorkers = static_cast<std::size_t>(launch.world);
    o.waitWorkers = false;  // the group's own rendezvous below waits for every rank
    o.timeout = to_ms(timeout_s);
    o.multiTenant = false;
    auto tcp = c10::make_intrusive<c10d::TCPStore>(launch.master_addr, o);
    impl_->store = launch.agent_store
                       ? c10::intrusive_ptr<c10d::Store>(
                             c10::make_intrusive<c10d::PrefixStore>(launch.store_prefix, tcp))
                       : c10::intrusive_ptr<c10d::Store>(tcp);
  } catch (const std::exception& e) {
    throw Error(where + ": cannot reach the rendezvous store at " + launch.master_addr + ":" +
                std::to_string(launch.master_port) + " within " + format_number(timeout_s) +
                " s (is rank 0 running, and the port free on its host?): " + e.what());
  }
  try {
    auto opts = c10d::ProcessGroupGloo::Options::create(to_ms(timeout_s));
    if (const char* ifname = std::getenv("GLOO_SOCKET_IFNAME"); ifname && *ifname)
      opts->devices.push_back(c10d::ProcessGroupGloo::createDeviceForInterface(ifname));
    else if (is_loopback(launch.master_addr))
      opts->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1"));
    else
      opts->devices.push_back(c10d::ProcessGroupGloo::createDefaultDevice());
    opts->threads = 2;
    impl_->group =
        c10::make_intrusive<c10d::ProcessGroupGloo>(impl_->store, launch.rank, launch.world, opts);
  } catch (const std::exception& e) {
    throw Error(where + ": the Gloo process group did not form within " + format_number(timeout_s) +
                " s (every one of the " + std::to_string(launch.world) +
                " ranks must start): " + e.what());
  }
#ifdef HGF_WITH_NCCL
  if (backend == Backend::Nccl) {
    try {
      // Its own key space in the store; NCCL's communicators form at the first reduction.
      auto opts = c10d::ProcessGroupNCCL::Options::create();
      opts->timeout = to_ms(timeout_s);
      impl_->nccl = c10::make_intrusive<c10d::ProcessGroupNCCL>(
          c10::make_intrusive<c10d::PrefixStore>("hgf_nccl", impl_->store), launch.rank,
          launch.world, opts);
    } catch (const std::exception& e) {
      throw Error(where + ": the NCCL process group could not be made: " + e.what());
    }
  }
#endif
}

Communicator::~Communicator() = default;

namespace {

// Waits for a collective, turning c10d's and Gloo's exceptions (a peer's closed socket, a
// timeout) into one message that says which rank saw it and what to look at.
template <class WorkPtr>
void wait_for(WorkPtr& work, const Launch& l, double timeout_s, const std::string& what) {
  try {
    work->wait(to_ms(timeout_s));
  } catch (const std::exception& e) {
    throw Error(l.describe() + ": " + what + " failed: another rank stopped, crashed or did not " +
                "answer within the " + format_number(timeout_s) +
                " s collective timeout (--dist-timeout); see its log. c10d said: " + e.what());
  }
}

}  // namespace

void Communicator::all_reduce_sum(std::vector<at::Tensor>& tensors, const std::string& what) {
  if (!impl_ || tensors.empty()) return;
  c10d::AllreduceOptions o;
  o.reduceOp = c10d::ReduceOp::SUM;
  o.timeout = to_ms(timeout_s_);
  // Gloo reduces one tensor per call here; several are queued and waited together.
  std::vector<std::vector<at::Tensor>> args(tensors.size());
  decltype(impl_->started) works;
  for (size_t i = 0; i < tensors.size(); ++i) {
    args[i] = {tensors[i]};
    works.push_back(impl_->on(tensors[i], [&](auto& g) { return g.allreduce(args[i], o); }));
  }
  for (auto& w : works) wait_for(w, launch_, timeout_s_, what);
}

void Communicator::start_all_reduce_sum(const at::Tensor& tensor) {
  if (!impl_) return;
  c10d::AllreduceOptions o;
  o.reduceOp = c10d::ReduceOp::SUM;
  o.timeout = to_ms(timeout_s_);
  impl_->started_args.push_back({tensor});
  auto& args = impl_->started_args.back();
  impl_->started.push_back(impl_->on(tensor, [&](auto& g) { return g.allreduce(args, o); }));
}

void Communicator::wait_started(const std::string& what) {
  if (!impl_) return;
  // Cleared however the waits end, so a failed step leaves nothing half-waited behind.
  auto works = std::move(impl_->started);
  auto args = std::move(impl_->started_args);
  impl_->started.clear();
  impl_->started_args.clear();
  for (auto& w : works) wait_for(w, launch_, timeout_s_, what);
}

void Communicator::broadcast(std::vector<at::Tensor>& tensors, int root, const std::string& what) {
  if (!impl_ || tensors.empty()) return;
  c10d::BroadcastOptions o;
  o.rootRank = root;
  o.rootTensor = 0;
  o.timeout = to_ms(timeout_s_);
  std::vector<std::vector<at::Tensor>> args(tensors.size());
  decltype(impl_->started) works;
  for (size_t i = 0; i < tensors.size(); ++i) {
    args[i] = {tensors[i]};
    works.push_back(impl_->on(tensors[i], [&](auto& g) { return g.broadcast(args[i], o); }));
  }
  for (auto& w : works) wait_for(w, launch_, timeout_s_, what);
}

double Communicator::average_gradients(const std::vector<at::Tensor>& params, int64_t bucket_bytes,
                                       const std::string& what) {
  if (!impl_) return 0;
  const auto t0 = std::chrono::steady_clock::now();
  torch::NoGradGuard g;
  // Buckets of consecutive gradients, in parameter order (identical on every rank).
  std::vector<std::vector<at::Tensor>> buckets(1);
  int64_t bytes = 0;
  for (const auto& p : params) {
    const auto& gr = p.grad();
    if (!gr.defined()) continue;
    const int64_t b = gr.numel() * static_cast<int64_t>(gr.element_size());
    if (!buckets.back().empty() && bytes + b > bucket_bytes) buckets.emplace_back(), bytes = 0;
    buckets.back().push_back(gr);
    bytes += b;
  }
  if (buckets.back().empty()) return 0;
  std::vector<at::Tensor> flats;
  for (const auto& bk : buckets) {
    std::vector<at::Tensor> views;
    for (const auto& gr : bk) views.push_back(gr.reshape({-1}));
    flats.push_back(torch::cat(views));
  }
  all_reduce_sum(flats, what);
  const double inv = 1.0 / world();
  for (size_t i = 0; i < buckets.size(); ++i) {
    flats[i].mul_(inv);
    int64_t off = 0;
    for (auto& gr : buckets[i]) {
      const int64_t n = gr.numel();
      gr.copy_(flats[i].narrow(0, off, n).view(gr.sizes()));
      off += n;
    }
  }
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

struct GradientReducer::Bucket {
  std::vector<size_t> members;  // indices into params_
  at::Tensor flat;              // their gradients, end to end
  size_t ready = 0;             // members whose gradient is in (armed pass)
};

GradientReducer::GradientReducer(Communicator& comm, const std::vector<at::Tensor>& params,
                                 int64_t bucket_bytes)
    : comm_(comm), bucket_bytes_(bucket_bytes) {
  for (const auto& p : params) (p.requires_grad() ? params_ : unhooked_).push_back(p);
  // The autograd engine runs each device's part of the pass on a thread of its own, so hooks of
  // parameters on two devices would run at once; one device keeps them on one thread.
  for (const auto& p : params_)
    check(p.device() == params_.front().device(), "GradientReducer",
          "the parameters are on more than one device (" + params_.front().device().str() + ", " +
              p.device().str() + "); use --allreduce after");
  build(std::vector<bool>(params_.size(), true));
  for (size_t i = 0; i < params_.size(); ++i)
    hooks_.push_back(params_[i].register_hook([this, i](const at::Tensor& g) {
      // An undefined gradient (autograd calls a leaf's hooks with one when nothing flowed to
      // it) leaves the slot to finish(), as a parameter the pass did not reach.
      if (armed_ && g.defined()) on_gradient(i, g);
    }));
}

GradientReducer::~GradientReducer() {
  for (size_t i = 0; i < hooks_.size(); ++i) params_[i].remove_hook(hooks_[i]);
}

void GradientReducer::build(const std::vector<bool>& include) {
  buckets_.clear();
  bucket_of_.assign(params_.size(), -1);
  offset_of_.assign(params_.size(), 0);
  seen_.assign(params_.size(), false);
  int64_t bytes = 0, numel = 0;
  const auto close = [&] {
    if (buckets_.empty() || buckets_.back()->flat.defined()) return;
    buckets_.back()->flat = at::empty({numel}, params_[buckets_.back()->members.front()].options());
  };
  for (size_t k = params_.size(); k-- > 0;) {
    if (!include[k]) continue;
    const int64_t b = params_[k].numel() * static_cast<int64_t>(params_[k].element_size());
    // A bucket is one flat tensor: a parameter of another dtype starts a new one (as in DDP).
    const bool other_type =
        !buckets_.empty() && !buckets_.back()->members.empty() &&
        params_[buckets_.back()->members.front()].scalar_type() != params_[k].scalar_type();
    if (buckets_.empty() || other_type ||
        (!buckets_.back()->members.empty() && bytes + b > bucket_bytes_)) {
      close();
      buckets_.push_back(std::make_unique<Bucket>());
      bytes = 0, numel = 0;
    }
    bucket_of_[k] = static_cast<int>(buckets_.size()) - 1;
    offset_of_[k] = numel;
    buckets_.back()->members.push_back(k);
    bytes += b, numel += params_[k].numel();
  }
  close();
}

void GradientReducer::arm() {
  armed_ = true;
  next_ = 0;
  early_numel_ = 0;
  awaited_ = 0;
  for (const int b : bucket_of_) awaited_ += b >= 0;
  for (auto& b : buckets_) b->ready = 0;
  seen_.assign(params_.size(), false);
}

void GradientReducer::on_gradient(size_t i, const at::Tensor& g) {
  seen_[i] = true;
  const int bi = bucket_of_[i];
  if (bi < 0) return;  // left out: finish() averages it on its own
  --awaited_;
  at::NoGradGuard ng;
  auto& b = *buckets_[static_cast<size_t>(bi)];
  auto slot = b.flat.narrow(0, offset_of_[i], params_[i].numel());
  const auto& acc = params_[i].grad();
  // The value .grad() will hold once autograd has added this pass's gradient.
  if (acc.defined())
    at::add_out(slot, acc.reshape({-1}), g.reshape({-1}));
  else
    slot.copy_(g.reshape({-1}));
  ++b.ready;
  start_ready_buckets();
}

void GradientReducer::start_ready_buckets() {
  while (next_ < buckets_.size() && buckets_[next_]->ready == buckets_[next_]->members.size()) {
    const auto& flat = buckets_[next_++]->flat;
    if (armed_ && awaited_ > 0) early_numel_ += flat.numel();  // runs under the rest of the pass
    comm_.start_all_reduce_sum(flat);
  }
}

double GradientReducer::finish(const std::string& what) {
  const auto t0 = std::chrono::steady_clock::now();
  armed_ = false;
  at::NoGradGuard ng;
  int64_t total = 0;
  for (const auto& b : buckets_) total += b->flat.numel();
  // Members the pass gave no gradient: what .grad() holds (an earlier micro-batch's, or the
  // zeros of zero_grad), else zeros that are not copied back.
  for (size_t k = next_; k < buckets_.size(); ++k) {
    auto& b = *buckets_[k];
    for (const size_t i : b.members) {
      if (seen_[i]) continue;
      auto slot = b.flat.narrow(0, offset_of_[i], params_[i].numel());
      const auto& acc = params_[i].grad();
      acc.defined() ? slot.copy_(acc.reshape({-1})) : slot.zero_();
      ++b.ready;
    }
  }
  start_ready_buckets();
  comm_.wait_started(what);
  const double inv = 1.0 / comm_.world();
  for (auto& b : buckets_) {
    b->flat.mul_(inv);
    for (const size_t i : b->members) {
      auto& acc = params_[i].mutable_grad();
      if (acc.defined()) acc.copy_(b->flat.narrow(0, offset_of_[i], acc.numel()).view(acc.sizes()));
    }
  }
  // Left-out parameters that got a gradient after all, averaged the unhidden way.
  // Also the parameters that did not require gradients when the reducer was made.
  // Which of them have one may differ between ranks (a branch one rank's data took), so the
  // ranks first agree on it: the candidates are the same list everywhere (the buckets are
  // agreed, the unhooked set is the model's), a rank without a gradient contributes zeros, and
  // every rank then issues the same reductions. Without that, the ranks would wait in different
  // collectives until --dist-timeout.
  std::vector<at::Tensor> left;
  for (size_t i = 0; i < params_.size(); ++i)
    if (bucket_of_[i] < 0) left.push_back(params_[i]);
  left.insert(left.end(), unhooked_.begin(), unhooked_.end());
  if (!left.empty() && comm_.world() > 1) {
    // One CPU tensor filled and read through its pointer: a frozen DINOv2 puts hundreds of
    // tensors here, and this runs every step.
    auto has = at::zeros({static_cast<int64_t>(left.size())}, at::kLong);
    auto* mine = has.data_ptr<int64_t>();
    for (size_t k = 0; k < left.size(); ++k) mine[k] = left[k].grad().defined() ? 1 : 0;
    std::vector<at::Tensor> agreed{has};
    comm_.all_reduce_sum(agreed, what + " (which left-out parameters got gradients)");
    const auto any = agreed[0].contiguous();
    const auto* some = any.data_ptr<int64_t>();
    std::vector<at::Tensor> late;
    for (size_t k = 0; k < left.size(); ++k) {
      if (some[k] == 0) continue;
      if (!left[k].grad().defined()) left[k].mutable_grad() = at::zeros_like(left[k]);
      late.push_back(left[k]);
    }
    if (!late.empty()) comm_.average_gradients(late, bucket_bytes_, what);
  }
  if (!pruned_) {
    // Decided once, from the first step (identical on every rank: the same graph): parameters
    // with no gradient at all leave the buckets, so no bucket waits for them again.
    // Agreed over ranks (a parameter stays if any rank had a gradient for it), so every rank
    // builds the same buckets even if their first steps' graphs differed.
    pruned_ = true;
    auto had = at::zeros({static_cast<int64_t>(params_.size())}, at::kLong);
    for (size_t i = 0; i < params_.size(); ++i)
      had[static_cast<int64_t>(i)] = seen_[i] || params_[i].grad().defined() ? 1 : 0;
    std::vector<at::Tensor> agreed{had};
    comm_.all_reduce_sum(agreed, what + " (which parameters get gradients)");
    std::vector<bool> include(params_.size());
    bool all = true;
    for (size_t i = 0; i < params_.size(); ++i)
      all = all && (include[i] = agreed[0][static_cast<int64_t>(i)].item<int64_t>() > 0);
    if (!all) build(include);
  }
  overlapped_share_ =
      total > 0 ? static_cast<double>(early_numel_) / static_cast<double>(total) : 0;
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void Communicator::require_agreement(const std::vector<Fact>& facts, const std::string& what) {
  if (!impl_ || facts.empty()) return;
  const auto n = static_cast<int64_t>(facts.size());
  auto mine = torch::empty({n}, torch::kLong);
  for (int64_t i = 0; i < n; ++i) mine[i] = facts[static_cast<size_t>(i)].value;
  std::vector<at::Tensor> lead{mine.clone()};
  broadcast(lead, 0, what);
  const auto differs = lead[0].ne(mine).to(torch::kLong);
  std::vector<at::Tensor> count{differs.clone()};
  all_reduce_sum(count, what);
  std::string here, elsewhere;
  int64_t worst = 0;
  for (int64_t i = 0; i < n; ++i) {
    const auto& f = facts[static_cast<size_t>(i)];
    if (differs[i].item<int64_t>() != 0)
      here += std::string(here.empty() ? "" : "; ") + f.name + " is " + std::to_string(f.value) +
              " here but " + std::to_string(lead[0][i].item<int64_t>()) + " on rank 0";
    const int64_t c = count[0][i].item<int64_t>();
    if (c > 0) elsewhere += std::string(elsewhere.empty() ? "" : ", ") + f.name;
    worst = std::max(worst, c);
  }
  const std::string advice =
      ": every rank must run the same command on the same data and run folder (a shared file "
      "system, docs/training.md)";
  if (!here.empty()) throw Error(launch_.describe() + ": " + what + " failed: " + here + advice);
  if (!elsewhere.empty())
    throw Error(launch_.describe() + ": " + what + " failed: " + std::to_string(worst) +
                (worst == 1 ? " rank differs" : " ranks differ") + " from rank 0 in " + elsewhere +
                " (its log names the values)" + advice);
}

}  // namespace hgf::train
