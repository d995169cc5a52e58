// --device resolution (core/device.hpp): the spellings accepted, the GPU a rank takes, and the
// errors on a LibTorch without CUDA (Debian's, this machine's) or with too few devices.
#include <gtest/gtest.h>

#include "core/device.hpp"
#include "support/errors.hpp"

namespace hgf {
namespace {

std::string error_of(const std::string& spec, int local_rank = 0) {
  return test::error_of([&] { resolve_device(spec, local_rank, "train"); });
}

TEST(Device, SpellingsAndTheirErrors) {
  EXPECT_EQ(resolve_device("cpu", 3, "train"), "cpu");
  for (const char* bad : {"gpu", "CPU", "cuda:", "cuda:-1", "cuda:1x", "cuda:00000", " cuda", ""}) {
    const auto e = error_of(bad);
    EXPECT_NE(e.find("train --device"), std::string::npos) << bad << ": " << e;
    EXPECT_NE(e.find("must be cpu, cuda, cuda:N or auto"), std::string::npos) << bad << ": " << e;
  }
}

TEST(Device, CudaIsTheRanksOwnGpuOrAClearError) {
  const int n = cuda_devices();
  if (n == 0) {
    // Debian's LibTorch has no CUDA: auto falls back, an explicit request is refused by name.
    EXPECT_EQ(resolve_device("auto", 1, "train"), "cpu");
    for (const char* spec : {"cuda", "cuda:0"}) {
      const auto e = error_of(spec);
      EXPECT_NE(e.find("train --device: '" + std::string(spec) + "' asks for CUDA"),
                std::string::npos)
          << e;
      EXPECT_NE(e.find("-DTorch_DIR"), std::string::npos) << e;
    }
    return;
  }
  // With CUDA: "cuda" is the GPU of the rank's LOCAL_RANK, one process per device.
  EXPECT_EQ(resolve_device("cuda", 0, "train"), "cuda:0");
  EXPECT_EQ(resolve_device("auto", 0, "train"), "cuda:0");
  EXPECT_EQ(resolve_device("cuda:" + std::to_string(n - 1), 0, "train"),
            "cuda:" + std::to_string(n - 1));
  EXPECT_NE(error_of("cuda", n).find("(LOCAL_RANK)"), std::string::npos);
  EXPECT_NE(error_of("cuda:" + std::to_string(n)).find("visible"), std::string::npos);
}

}  // namespace
}  // namespace hgf
