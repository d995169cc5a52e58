// Admission of /v1/infer requests: `workers` may compute at once (each with its own model copy,
// identified by its slot) and at most `queue` more may wait for one; a request beyond that is
// refused at once (the server answers 503 with Retry-After) rather than piling up memory, and a
// waiting request gives up at its deadline. Torch-free; thread-safe.
#pragma once

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <optional>
#include <vector>

namespace hgf::serve {

class Admission {
 public:
  using Clock = std::chrono::steady_clock;
  enum class Refusal { QueueFull, TimedOut, Stopping };

  Admission(int workers, int queue);

  // Holds a worker slot; gives it back on destruction.
  class Ticket {
   public:
    Ticket(Ticket&& o) noexcept : a_(o.a_), slot_(o.slot_) { o.a_ = nullptr; }
    Ticket(const Ticket&) = delete;
    Ticket& operator=(const Ticket&) = delete;
    Ticket& operator=(Ticket&&) = delete;
    ~Ticket();
    int slot() const { return slot_; }

   private:
    friend class Admission;
    Ticket(Admission* a, int slot) : a_(a), slot_(slot) {}
    Admission* a_;
    int slot_;
  };

  // A slot, waiting until `deadline` for one; or why not: the queue is full (checked at once),
  // the deadline passed, or stop() was called.
  std::optional<Ticket> enter(Clock::time_point deadline, Refusal& why);
  // Wakes every waiter with Refusal::Stopping and refuses new ones (shutdown).
  void stop();

  int waiting() const;
  int in_flight() const;

 private:
  void release(int slot);
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::vector<bool> busy_;
  int queue_, waiting_ = 0, in_flight_ = 0;
  bool stopping_ = false;
};

}  // namespace hgf::serve
