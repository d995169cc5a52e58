// A model folder's config.json -> ModelConfig::from_json (types, enums, bounds, unknown keys).
#include "fuzz_util.hpp"
#include "model/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto j = nlohmann::json::parse(data, data + size, nullptr, false);
  if (j.is_discarded()) return 0;  // syntax errors are the JSON library's (read_json reports them)
  hgf::fuzz::expect_clean([&] {
    const auto c = hgf::model::ModelConfig::from_json(j, "fuzz/config.json");
    // What was accepted must round-trip.
    (void)hgf::model::ModelConfig::from_json(c.to_json(), "round trip");
  });
  return 0;
}
