// Image decoding: the first byte picks 16-bit depth PNG (load_depth, mm), RGB (PNG/JPEG through
// the decoder or stb), the depth .npy path, or (3) a PNG built around the input: IHDR from the
// next five bytes, the rest deflated as the image data and every CRC computed, so that the
// decoder behind the container checks (inflation, the row filters, each layout's conversion)
// is what the fuzzer reaches.
#include <zlib.h>

#include <string>

#include "fuzz_util.hpp"
#include "render/image_io.hpp"

namespace {

void put_be32(std::string& b, uint32_t v) {
  for (int k = 3; k >= 0; --k) b.push_back(static_cast<char>(v >> (8 * k)));
}

std::string chunk(const std::string& type, const std::string& data) {
  std::string c;
  put_be32(c, static_cast<uint32_t>(data.size()));
  c += type + data;
  put_be32(c, static_cast<uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(c.data() + 4),
                                          static_cast<uInt>(c.size() - 4))));
  return c;
}

std::string built_png(const uint8_t* d, size_t n) {
  static constexpr uint8_t kDepth[] = {1, 2, 4, 8, 16}, kColour[] = {0, 2, 3, 4, 6};
  std::string ihdr;
  put_be32(ihdr, 1u + d[0] % 48);
  put_be32(ihdr, 1u + d[1] % 48);
  ihdr.push_back(static_cast<char>(kDepth[d[2] % 5]));
  ihdr.push_back(static_cast<char>(kColour[d[3] % 5]));
  ihdr += std::string(2, '\0');
  ihdr.push_back(static_cast<char>(d[4] & 1));  // Adam7 or not
  uLongf zn = compressBound(static_cast<uLong>(n - 5));
  std::string z(zn, '\0');
  if (compress(reinterpret_cast<Bytef*>(z.data()), &zn, d + 5, static_cast<uLong>(n - 5)) != Z_OK)
    return {};
  z.resize(zn);
  std::string plte;  // a palette for colour type 3
  for (int i = 0; i < 256 * 3; ++i) plte.push_back(static_cast<char>(i));
  return "\x89PNG\r\n\x1a\n" + chunk("IHDR", ihdr) +
         (kColour[d[3] % 5] == 3 ? chunk("PLTE", plte) : "") + chunk("IDAT", z) + chunk("IEND", "");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const int which = data[0] % 4;
  std::string built;
  if (which == 3) {
    if (size < 6) return 0;
    built = built_png(data + 1, size - 1);
    if (built.empty()) return 0;
  }
  const auto path = which == 3
                        ? hgf::fuzz::temp_file(reinterpret_cast<const uint8_t*>(built.data()),
                                               built.size(), ".png")
                        : hgf::fuzz::temp_file(data + 1, size - 1, which == 2 ? ".npy" : ".png");
  hgf::fuzz::expect_clean([&] {
    if (which == 1 || which == 3) {
      const auto img = hgf::render::load_rgb(path);
      if (img.rgb.size() != static_cast<size_t>(img.width) * img.height * 3) std::abort();
    }
    if (which != 1) {
      const auto d =
          which == 3 ? hgf::render::load_depth_png16(path, 1e-3) : hgf::render::load_depth(path);
      if (d.metres.size() != static_cast<size_t>(d.width) * d.height) std::abort();
    }
  });
  return 0;
}
