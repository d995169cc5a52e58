// parallel_for_each: every index runs exactly once on any thread count (counted per index, not
// trusted to the queue), nothing runs for n = 0, more threads than jobs are fine, and a job's
// exception comes back to the caller after the others stop taking indices.
#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <vector>

#include "core/parallel.hpp"

namespace hgf {
namespace {

TEST(ParallelForEach, RunsEveryIndexOnceOnAnyThreadCount) {
  for (const int threads : {0, 1, 2, 3, 64}) {
    for (const size_t n : {size_t{0}, size_t{1}, size_t{7}, size_t{1000}}) {
      std::vector<std::atomic<int>> hits(n);
      std::vector<size_t> out(n, 0);
      parallel_for_each(n, threads, [&](size_t i) {
        ++hits[i];
        out[i] = i * i;
      });
      for (size_t i = 0; i < n; ++i) {
        EXPECT_EQ(hits[i].load(), 1) << "index " << i << ", " << threads << " threads";
        EXPECT_EQ(out[i], i * i);
      }
    }
  }
}

TEST(ParallelForEach, AJobsExceptionReachesTheCaller) {
  for (const int threads : {1, 2, 4}) {
    std::atomic<int> ran{0};
    EXPECT_THROW(parallel_for_each(100, threads,
                                   [&](size_t i) {
                                     ++ran;
                                     if (i == 3) throw std::runtime_error("job 3");
                                   }),
                 std::runtime_error);
    EXPECT_GE(ran.load(), 4);  // 0..3 at least; the rest may stop early
    EXPECT_LE(ran.load(), 100);
  }
}

}  // namespace
}  // namespace hgf
