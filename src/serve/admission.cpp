#include "serve/admission.hpp"

#include <algorithm>

#include "core/error.hpp"

namespace hgf::serve {

Admission::Admission(int workers, int queue)
    : busy_(static_cast<size_t>(std::max(workers, 0))), queue_(queue) {
  check(workers >= 1 && queue >= 0, "serve", "need at least one worker and a queue of >= 0");
}

Admission::Ticket::~Ticket() {
  if (a_) a_->release(slot_);
}

std::optional<Admission::Ticket> Admission::enter(Clock::time_point deadline, Refusal& why) {
  std::unique_lock<std::mutex> lock(mu_);
  const int workers = static_cast<int>(busy_.size());
  if (stopping_) {
    why = Refusal::Stopping;
    return std::nullopt;
  }
  if (in_flight_ + waiting_ >= workers + queue_) {
    why = Refusal::QueueFull;
    return std::nullopt;
  }
  ++waiting_;
  const bool got =
      cv_.wait_until(lock, deadline, [&] { return stopping_ || in_flight_ < workers; });
  --waiting_;
  if (stopping_ || !got) {
    why = stopping_ ? Refusal::Stopping : Refusal::TimedOut;
    return std::nullopt;
  }
  const auto it = std::find(busy_.begin(), busy_.end(), false);
  *it = true;
  ++in_flight_;
  return Ticket(this, static_cast<int>(it - busy_.begin()));
}

void Admission::release(int slot) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    busy_[static_cast<size_t>(slot)] = false;
    --in_flight_;
  }
  cv_.notify_one();
}

void Admission::stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
}

int Admission::waiting() const {
  std::lock_guard<std::mutex> lock(mu_);
  return waiting_;
}

int Admission::in_flight() const {
  std::lock_guard<std::mutex> lock(mu_);
  return in_flight_;
}

}  // namespace hgf::serve
