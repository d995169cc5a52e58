// core/progress: the ETA formatting a person reads, against hand-written answers.
#include "core/progress.hpp"

#include <gtest/gtest.h>

namespace hgf {
namespace {

TEST(Progress, DurationsAreHumanReadable) {
  EXPECT_EQ(format_duration(12.4), "12s");
  EXPECT_EQ(format_duration(187), "3m07s");
  EXPECT_EQ(format_duration(3720), "1h02m");
  EXPECT_EQ(format_duration(-1), "?");
}

}  // namespace
}  // namespace hgf
