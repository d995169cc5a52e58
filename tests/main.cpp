// Test entry point: the same start-up as the CLI (thread count from HGF_THREADS or cores).
#include <gtest/gtest.h>

#include "core/runtime.hpp"

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  hgf::init_runtime();
  return RUN_ALL_TESTS();
}
