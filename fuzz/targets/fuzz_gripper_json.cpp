// Gripper JSON -> labels::load_gripper (every key required, metres, validated).
#include "fuzz_util.hpp"
#include "labels/gripper.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = hgf::fuzz::temp_file(data, size, ".json");
  hgf::fuzz::expect_clean([&] {
    const auto g = hgf::labels::load_gripper(path);
    (void)g.boxes(g.max_opening);
  });
  return 0;
}
