// safetensors bytes (8-byte header length, JSON header, tensor data) -> parse_safetensors.
#include "core/safetensors.hpp"
#include "fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  hgf::fuzz::expect_clean([&] {
    const auto f =
        hgf::safetensors::parse_safetensors(hgf::fuzz::as_string(data, size), "fuzz.safetensors");
    // A parsed file must re-serialise (offsets and sizes consistent).
    (void)hgf::safetensors::to_bytes(f);
  });
  return 0;
}
