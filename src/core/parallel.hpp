// Independent jobs 0..n-1 on a few threads, each taking the next index: the work queue that
// synth, the simulator and the rigid ICP's restarts share. Results go where the job writes
// them (by index), so the outcome does not depend on the thread count or the schedule.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <system_error>
#include <thread>
#include <vector>

namespace hgf {

// Runs job(i) for every i in [0, n) on up to `threads` threads (0: the hardware's; never more
// than n), the calling thread one of them. A job's exception stops the others taking new
// indices and is rethrown here after every thread has joined (the first one thrown). A thread
// that cannot be started (a process limit) is not an error: the running threads take its jobs.
template <class Job>
void parallel_for_each(size_t n, int threads, Job&& job) {
  if (n == 0) return;
  if (threads <= 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  threads = static_cast<int>(std::min<size_t>(static_cast<size_t>(threads), n));
  std::atomic<size_t> next{0};
  std::mutex failure_mutex;
  std::exception_ptr failure;
  auto work = [&] {
    for (size_t i = next++; i < n; i = next++) {
      try {
        job(i);
      } catch (...) {
        const std::lock_guard<std::mutex> lock(failure_mutex);
        if (!failure) failure = std::current_exception();
        next = n;
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) {
    try {
      pool.emplace_back(work);
    } catch (const std::system_error&) {
      break;
    }
  }
  work();
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace hgf
