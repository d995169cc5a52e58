// .npz archives (zip through libzip, stored or deflated members) -> npy::read_npz.
#include "core/npy.hpp"
#include "fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = hgf::fuzz::temp_file(data, size, ".npz");
  hgf::fuzz::expect_clean([&] { hgf::npy::read_npz(path); });
  return 0;
}
