// The JSON inputs of `infer`: the first byte picks the parser (hands, boxes-only hands,
// intrinsics, extrinsics), the rest is the file.
#include "deploy/inputs.hpp"
#include "fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const int which = data[0] % 4;
  const auto path = hgf::fuzz::temp_file(data + 1, size - 1, ".json");
  hgf::fuzz::expect_clean([&] {
    switch (which) {
      case 0:
        hgf::deploy::load_hands(path);
        break;
      case 1:
        hgf::deploy::load_hands(path, true);
        break;
      case 2:
        hgf::deploy::load_intrinsics(path);
        break;
      default:
        hgf::deploy::load_extrinsics(path);
    }
  });
  return 0;
}
