// .npy bytes -> npy::parse (dtype, header dict, shape, data length).
#include "core/npy.hpp"
#include "fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  hgf::fuzz::expect_clean([&] {
    const auto a = hgf::npy::parse(hgf::fuzz::as_string(data, size), "fuzz.npy");
    if (static_cast<int64_t>(a.data.size()) != a.numel()) std::abort();
  });
  return 0;
}
