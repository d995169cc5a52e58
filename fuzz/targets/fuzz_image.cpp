// Image decoding: the first byte picks 16-bit depth PNG (load_depth, mm), RGB (PNG/JPEG through
// stb) or the depth .npy path.
#include "fuzz_util.hpp"
#include "render/image_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const int which = data[0] % 3;
  const auto path = hgf::fuzz::temp_file(data + 1, size - 1, which == 2 ? ".npy" : ".png");
  hgf::fuzz::expect_clean([&] {
    if (which == 1) {
      const auto img = hgf::render::load_rgb(path);
      if (img.rgb.size() != static_cast<size_t>(img.width) * img.height * 3) std::abort();
    } else {
      const auto d = hgf::render::load_depth(path);
      if (d.metres.size() != static_cast<size_t>(d.width) * d.height) std::abort();
    }
  });
  return 0;
}
