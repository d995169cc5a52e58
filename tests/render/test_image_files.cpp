// Image files are checked before they are decoded (#17): a PNG with a broken chunk CRC or cut
// short, a JPEG cut inside its scan, a header declaring 16000 × 16000 pixels, a folder. The
// corrupt files are made here from intact ones written by stb_image_write, and the PNG header
// is re-signed with zlib's own crc32, so only the property under test is wrong.
#include <gtest/gtest.h>
#include <stb/stb_image.h>
#include <stb/stb_image_write.h>
#include <zlib.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "render/image_io.hpp"
#include "support/errors.hpp"
#include "support/png16.hpp"
#include "support/scratch.hpp"

namespace hgf {
namespace {

std::string read(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
void write(const std::string& p, const std::string& b) {
  std::ofstream(p, std::ios::binary).write(b.data(), static_cast<std::streamsize>(b.size()));
}
void put_be32(std::string& b, size_t at, uint32_t v) {
  for (int k = 0; k < 4; ++k) b[at + static_cast<size_t>(k)] = static_cast<char>(v >> (24 - 8 * k));
}

// A 32 × 24 RGB image of noise (so the compressed data is not trivially short).
std::vector<uint8_t> noise(int w, int h) {
  std::vector<uint8_t> px(static_cast<size_t>(w * h * 3));
  uint32_t s = 12345;
  for (auto& v : px) v = static_cast<uint8_t>((s = s * 1664525u + 1013904223u) >> 24);
  return px;
}

// A PNG of `channels` samples of `depth` bits per pixel, each row filtered with
// filters[y % filters.size()] (PNG spec 1.2, section 6: the filter predicts from the unfiltered
// neighbours a, b, c) and deflated by zlib: an encoder of the test's own, so the decoder under
// test is compared with stb_image on every filter type at both depths.
std::string encode_png(int w, int h, int channels, int depth, const std::vector<uint8_t>& samples,
                       const std::vector<int>& filters) {
  const size_t bpp = static_cast<size_t>(channels * depth / 8), row = static_cast<size_t>(w) * bpp;
  std::vector<uint8_t> raw;
  for (int y = 0; y < h; ++y) {
    const int f = filters[static_cast<size_t>(y) % filters.size()];
    raw.push_back(static_cast<uint8_t>(f));
    const uint8_t* cur = samples.data() + static_cast<size_t>(y) * row;
    const uint8_t* prev = y > 0 ? cur - row : nullptr;
    for (size_t i = 0; i < row; ++i) {
      const int a = i >= bpp ? cur[i - bpp] : 0, b = prev ? prev[i] : 0,
                c = i >= bpp && prev ? prev[i - bpp] : 0;
      const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
      const int pred[5] = {0, a, b, (a + b) / 2, pa <= pb && pa <= pc ? a : pb <= pc ? b : c};
      raw.push_back(static_cast<uint8_t>(cur[i] - (f <= 4 ? pred[f] : 0)));  // > 4: no filter
    }
  }
  uLongf zn = compressBound(static_cast<uLong>(raw.size()));
  std::string z(zn, '\0');
  EXPECT_EQ(
      compress(reinterpret_cast<Bytef*>(z.data()), &zn, raw.data(), static_cast<uLong>(raw.size())),
      Z_OK);
  z.resize(zn);
  const auto chunk = [](const std::string& type, const std::string& data) {
    std::string c(4, '\0');
    put_be32(c, 0, static_cast<uint32_t>(data.size()));
    c += type + data + std::string(4, '\0');
    put_be32(c, c.size() - 4,
             static_cast<uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(c.data() + 4),
                                         static_cast<uInt>(type.size() + data.size()))));
    return c;
  };
  std::string ihdr(13, '\0');
  put_be32(ihdr, 0, static_cast<uint32_t>(w));
  put_be32(ihdr, 4, static_cast<uint32_t>(h));
  ihdr[8] = static_cast<char>(depth);
  ihdr[9] = static_cast<char>(channels == 1 ? 0 : channels == 2 ? 4 : channels == 3 ? 2 : 6);
  return "\x89PNG\r\n\x1a\n" + chunk("IHDR", ihdr) + chunk("IDAT", z) + chunk("IEND", "");
}

// The PNG decoder (one inflation, the five row filters undone here) against stb_image, an
// independent implementation, on every layout it decodes itself: grey, grey + alpha, RGB and
// RGBA at 8 and 16 bits, each with every filter type and all five mixed; decode_rgb converts as
// stb does (grey replicated, alpha dropped, 16 bits to their high byte), and a 16-bit grey PNG
// read as depth gives stb's 16-bit samples.
TEST(ImageFiles, PngDecodingMatchesStbImageForEveryLayoutAndFilter) {
  const auto dir = test::scratch_dir("image_files", "png_decoder");
  const int w = 19, h = 11;
  uint32_t seed = 777;
  for (const int depth : {8, 16})
    for (const int channels : {1, 2, 3, 4})
      for (const auto& filters :
           std::vector<std::vector<int>>{{0}, {1}, {2}, {3}, {4}, {0, 1, 2, 3, 4}}) {
        // Noise over a gradient: every predictor matters, and sums wrap around 255.
        std::vector<uint8_t> samples(static_cast<size_t>(w * h * channels * depth / 8));
        for (size_t i = 0; i < samples.size(); ++i)
          samples[i] = static_cast<uint8_t>(3 * i + ((seed = seed * 1664525u + 1013904223u) >> 28));
        const auto path = dir + "/d" + std::to_string(depth) + "c" + std::to_string(channels) +
                          "f" + std::to_string(filters.size() == 1 ? filters[0] : 9) + ".png";
        write(path, encode_png(w, h, channels, depth, samples, filters));
        const std::string what = path.substr(dir.size());
        int sw = 0, sh = 0, sn = 0;
        std::unique_ptr<stbi_uc, void (*)(void*)> ref(stbi_load(path.c_str(), &sw, &sh, &sn, 3),
                                                      stbi_image_free);
        ASSERT_NE(ref, nullptr) << what;
        const auto img = render::load_rgb(path);
        ASSERT_EQ(img.width, w);
        ASSERT_EQ(img.height, h);
        EXPECT_TRUE(std::equal(img.rgb.begin(), img.rgb.end(), ref.get())) << what;
        if (depth == 16 && channels == 1) {
          std::unique_ptr<stbi_us, void (*)(void*)> ref16(
              stbi_load_16(path.c_str(), &sw, &sh, &sn, 1), stbi_image_free);
          ASSERT_NE(ref16, nullptr) << what;
          const auto d = render::load_depth_png16(path, 1.0);
          for (size_t i = 0; i < d.metres.size(); ++i)
            ASSERT_EQ(d.metres[i], static_cast<float>(ref16.get()[i])) << what << " sample " << i;
        }
      }
  // stb_image_write's own files (it picks a filter per row) decode as stb reads them too.
  for (const int comp : {1, 2, 3, 4}) {
    std::vector<uint8_t> px(static_cast<size_t>(w * h * comp));
    for (size_t i = 0; i < px.size(); ++i) px[i] = static_cast<uint8_t>((i * 7) ^ (i >> 3));
    const auto path = dir + "/stb" + std::to_string(comp) + ".png";
    ASSERT_NE(stbi_write_png(path.c_str(), w, h, comp, px.data(), w * comp), 0);
    int sw = 0, sh = 0, sn = 0;
    std::unique_ptr<stbi_uc, void (*)(void*)> ref(stbi_load(path.c_str(), &sw, &sh, &sn, 3),
                                                  stbi_image_free);
    const auto img = render::load_rgb(path);
    EXPECT_TRUE(std::equal(img.rgb.begin(), img.rgb.end(), ref.get())) << comp;
  }
  // A filter byte beyond the five is named.
  const auto bad =
      encode_png(w, h, 3, 8, std::vector<uint8_t>(static_cast<size_t>(w * h * 3), 9), {7});
  write(dir + "/filter7.png", bad);
  const auto e = test::error_of([&] { render::load_rgb(dir + "/filter7.png"); });
  EXPECT_NE(e.find("filter7.png: PNG row 0 has filter type 7 (0-4 exist; corrupt file)"),
            std::string::npos)
      << e;
}

TEST(ImageFiles, CorruptAndTruncatedContainersAreRefusedBeforeDecoding) {
  const auto dir = test::scratch_dir("image_files", "containers");
  const int w = 32, h = 24;
  const auto px = noise(w, h);
  const auto png = dir + "/ok.png", jpg = dir + "/ok.jpg";
  ASSERT_NE(stbi_write_png(png.c_str(), w, h, 3, px.data(), w * 3), 0);
  ASSERT_NE(stbi_write_jpg(jpg.c_str(), w, h, 3, px.data(), 90), 0);
  // The intact files load, with their size.
  EXPECT_EQ(render::load_rgb(png).width, w);
  EXPECT_EQ(render::load_rgb(jpg).height, h);
  const auto file = render::read_image(png);
  EXPECT_EQ((std::array<int, 2>{file.width, file.height}), (std::array<int, 2>{w, h}));

  // One flipped bit in the pixel data: the IDAT chunk's CRC no longer matches.
  auto b = read(png);
  const auto idat = b.find("IDAT");
  ASSERT_NE(idat, std::string::npos);
  b[idat + 10] = static_cast<char>(b[idat + 10] ^ 0x01);
  write(dir + "/crc.png", b);
  auto e = test::error_of([&] { render::load_rgb(dir + "/crc.png"); });
  EXPECT_NE(e.find(dir + "/crc.png: PNG chunk 'IDAT' at byte " + std::to_string(idat - 4) +
                   " fails its CRC"),
            std::string::npos)
      << e;
  // The same flip with the CRC recomputed over the bad bytes (what a broken encoder writes):
  // the chunks check out, the deflate stream does not. And a stream that ends early, intact.
  auto recrc = [&](std::string bytes) {
    const auto at = bytes.find("IDAT");
    const uint32_t len = (uint32_t{static_cast<uint8_t>(bytes[at - 4])} << 24) |
                         (uint32_t{static_cast<uint8_t>(bytes[at - 3])} << 16) |
                         (uint32_t{static_cast<uint8_t>(bytes[at - 2])} << 8) |
                         uint32_t{static_cast<uint8_t>(bytes[at - 1])};
    const auto crc = static_cast<uint32_t>(
        crc32(0, reinterpret_cast<const Bytef*>(bytes.data() + at), static_cast<uInt>(len + 4)));
    for (int k = 0; k < 4; ++k)
      bytes[at + 4 + len + static_cast<size_t>(k)] = static_cast<char>(crc >> (24 - 8 * k));
    return bytes;
  };
  write(dir + "/deflate.png", recrc(b));
  e = test::error_of([&] { render::load_rgb(dir + "/deflate.png"); });
  EXPECT_NE(e.find("deflate.png: PNG image data"), std::string::npos) << e;
  EXPECT_NE(e.find("(corrupt file)"), std::string::npos) << e;
  {
    // A stream that is valid but holds one row too few: re-encode the pixels of h - 1 rows
    // under the h-row header.
    const auto shorter = dir + "/short_src.png";
    ASSERT_NE(stbi_write_png(shorter.c_str(), w, h - 1, 3, px.data(), w * 3), 0);
    auto s = read(shorter);
    s[16 + 4 + 3] = static_cast<char>(h);  // IHDR height (big-endian, < 256)
    const auto ihdr_crc =
        static_cast<uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(s.data() + 12), 17));
    for (int k = 0; k < 4; ++k)
      s[29 + static_cast<size_t>(k)] = static_cast<char>(ihdr_crc >> (24 - 8 * k));
    write(dir + "/short.png", s);
    e = test::error_of([&] { render::load_rgb(dir + "/short.png"); });
    EXPECT_NE(e.find("short.png: PNG image data holds " + std::to_string((h - 1) * (1 + 3 * w)) +
                     " bytes of scanlines, the header implies " + std::to_string(h * (1 + 3 * w))),
              std::string::npos)
        << e;
  }
  // Cut in half, and cut just before IEND.
  const auto full = read(png);
  write(dir + "/half.png", full.substr(0, full.size() / 2));
  e = test::error_of([&] { render::load_rgb(dir + "/half.png"); });
  EXPECT_NE(e.find("truncated PNG"), std::string::npos) << e;
  write(dir + "/noiend.png", full.substr(0, full.size() - 12));
  e = test::error_of([&] { render::load_rgb(dir + "/noiend.png"); });
  EXPECT_NE(e.find("truncated PNG (no IEND chunk"), std::string::npos) << e;

  // A JPEG cut inside its scan data has no end-of-image marker.
  const auto j = read(jpg);
  write(dir + "/cut.jpg", j.substr(0, j.size() * 3 / 4));
  e = test::error_of([&] { render::load_rgb(dir + "/cut.jpg"); });
  EXPECT_EQ(e, dir + "/cut.jpg: truncated JPEG (no end-of-image marker after the last scan)");

  // Data after the end-of-image marker (a Motion Photo's video, a camera trailer, even one with
  // marker-like bytes) is not part of the image.
  write(dir + "/trailer.jpg", j + std::string("\xFF\xDA\x00\x08video", 9));
  EXPECT_EQ(render::load_rgb(dir + "/trailer.jpg").width, w);
  // A folder where a file is expected.
  e = test::error_of([&] { render::load_rgb(dir); });
  EXPECT_NE(e.find("is not a regular file"), std::string::npos) << e;
}

TEST(ImageFiles, HeadersDeclaringHugeImagesAreRefusedBeforeTheirPixelsAreAllocated) {
  const auto dir = test::scratch_dir("image_files", "huge");
  const auto px = noise(4, 4);
  const auto png = dir + "/small.png";
  ASSERT_NE(stbi_write_png(png.c_str(), 4, 4, 3, px.data(), 12), 0);
  // IHDR: length (4) 'IHDR' width height ...; rewrite the size and re-sign the chunk.
  auto b = read(png);
  ASSERT_EQ(b.substr(12, 4), "IHDR");
  put_be32(b, 16, 16000);
  put_be32(b, 20, 16000);
  put_be32(b, 8 + 4 + 4 + 13,
           static_cast<uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(b.data() + 12), 17)));
  write(dir + "/huge.png", b);
  for (const auto& e : {test::error_of([&] { render::read_image(dir + "/huge.png"); }),
                        test::error_of([&] { render::load_rgb(dir + "/huge.png"); }),
                        test::error_of([&] { render::load_depth(dir + "/huge.png"); })})
    EXPECT_NE(e.find("huge.png: the "), std::string::npos) << e;
  const auto e = test::error_of([&] { render::load_rgb(dir + "/huge.png"); });
  EXPECT_NE(e.find("declares 16000x16000 pixels, above the limit of 67108864 pixels"),
            std::string::npos)
      << e;
  // A depth PNG of another size than the frame's is refused from its header, naming both.
  test::write_png16(dir + "/1024.png", 1024, 768, std::vector<uint16_t>(1024 * 768, 500));
  const render::ExpectedSize frame{640, 480, "intrinsics.json"};
  const auto size = test::error_of([&] { render::load_depth(dir + "/1024.png", 1e-3, &frame); });
  EXPECT_NE(size.find("1024.png: the depth image is 1024x768 but intrinsics.json is for 640x480"),
            std::string::npos)
      << size;
  // An empty file says so (stb's last guess was "no SOI", a JPEG's start marker).
  write(dir + "/empty.png", "");
  for (const auto& empty : {test::error_of([&] { render::load_rgb(dir + "/empty.png"); }),
                            test::error_of([&] { render::load_depth(dir + "/empty.png"); })})
    EXPECT_NE(empty.find("empty.png: the "), std::string::npos) << empty;
  EXPECT_NE(test::error_of([&] {
              render::load_depth(dir + "/empty.png");
            }).find("the depth file is empty (0 bytes)"),
            std::string::npos);
}

TEST(ImageFiles, DepthPngsGetTheSameChecks) {
  const auto dir = test::scratch_dir("image_files", "depth");
  render::DepthImage d;
  d.width = 8;
  d.height = 6;
  d.metres.assign(48, 0.5f);
  const auto path = dir + "/depth.png";
  render::write_depth_png16(path, d);
  EXPECT_FLOAT_EQ(render::load_depth(path).metres[7], 0.5f);
  auto b = read(path);
  const auto at = b.find("IDAT") + 6;
  b[at] = static_cast<char>(b[at] ^ 0x10);
  write(dir + "/bad.png", b);
  const auto e = test::error_of([&] { render::load_depth(dir + "/bad.png"); });
  EXPECT_NE(e.find("PNG chunk 'IDAT'"), std::string::npos) << e;
}

}  // namespace
}  // namespace hgf
