// One HOGraspNet per-frame annotation JSON (UTF-8, optional BOM) -> parse_hograspnet_frame.
#include "data/hograspnet.hpp"
#include "fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  hgf::fuzz::expect_clean(
      [&] { hgf::data::parse_hograspnet_frame(hgf::fuzz::as_string(data, size), "fuzz.json"); });
  return 0;
}
