#include "core/runtime.hpp"

#include <ATen/Parallel.h>
#include <gtest/gtest.h>

#include <cstdlib>

#include "core/error.hpp"

namespace hgf {
namespace {

TEST(Runtime, HonoursHgfThreadsAndRejectsGarbage) {
  const int before = at::get_num_threads();
  setenv("HGF_THREADS", "1", 1);
  EXPECT_EQ(init_runtime().threads, 1);
  EXPECT_EQ(init_runtime().threads_src, "HGF_THREADS");
  setenv("HGF_THREADS", "two", 1);
  EXPECT_THROW(init_runtime(), Error);
  setenv("HGF_THREADS", "0", 1);
  EXPECT_THROW(init_runtime(), Error);
  unsetenv("HGF_THREADS");
  const auto info = init_runtime();
  EXPECT_EQ(info.threads_src, "hardware_concurrency");
  EXPECT_GE(info.threads, 1);
  EXPECT_FALSE(info.blas.empty());
  at::set_num_threads(before);
}

}  // namespace
}  // namespace hgf
