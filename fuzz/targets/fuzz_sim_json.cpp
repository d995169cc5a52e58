// The JSON inputs of `simulate`: the first byte picks the parser (trial options file, primitive
// description), the rest is the text.
#include "core/json_io.hpp"
#include "fuzz_util.hpp"
#include "labels/primitive.hpp"
#include "sim/options.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const int which = data[0] % 2;
  const auto path = hgf::fuzz::temp_file(data + 1, size - 1, ".json");
  hgf::fuzz::expect_clean([&] {
    if (which == 0) {
      const auto o = hgf::sim::load_sim_options(path);
      (void)hgf::sim::sim_options_from_json(hgf::sim::to_json(o), "roundtrip");
      return;
    }
    const auto j = hgf::read_json_file(path, "the primitive description");
    const auto p = hgf::labels::primitive_from_json(j, "--primitive");
    (void)p.mesh();
  });
  return 0;
}
