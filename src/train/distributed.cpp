#include "train/distributed.hpp"

// ProcessGroupGloo.hpp compiles its contents only with this (LibTorch's own build defines it).
#ifndef USE_C10D_GLOO
#define USE_C10D_GLOO 1
#endif
#include <torch/torch.h>
#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/error.hpp"

namespace hgf::train {

struct Communicator::Impl {
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
};

namespace {

bool is_loopback(const std::string& host) {
  return host == "localhost" || host.rfind("127.", 0) == 0 || host == "::1";
}

std::chrono::milliseconds to_ms(double s) {
  return std::chrono::milliseconds(static_cast<int64_t>(std::llround(s * 1000)));
}

}  // namespace

Communicator::Communicator(const Launch& launch, double timeout_s)
    : launch_(launch), timeout_s_(timeout_s) {
  check(std::isfinite(timeout_s) && timeout_s >= 1 && timeout_s <= 86400, "--dist-timeout",
        "must be in [1, 86400] seconds, got " + format_number(timeout_s));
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
                " s collective timeout (--dist-timeout); see its log. Gloo said: " + e.what());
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
  std::vector<decltype(impl_->group->allreduce(args[0], o))> works;  // Work's home moved in 2.x
  for (size_t i = 0; i < tensors.size(); ++i) {
    args[i] = {tensors[i]};
    works.push_back(impl_->group->allreduce(args[i], o));
  }
  for (auto& w : works) wait_for(w, launch_, timeout_s_, what);
}

void Communicator::broadcast(std::vector<at::Tensor>& tensors, int root, const std::string& what) {
  if (!impl_ || tensors.empty()) return;
  c10d::BroadcastOptions o;
  o.rootRank = root;
  o.rootTensor = 0;
  o.timeout = to_ms(timeout_s_);
  std::vector<std::vector<at::Tensor>> args(tensors.size());
  std::vector<decltype(impl_->group->broadcast(args[0], o))> works;
  for (size_t i = 0; i < tensors.size(); ++i) {
    args[i] = {tensors[i]};
    works.push_back(impl_->group->broadcast(args[i], o));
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
