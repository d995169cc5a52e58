// A minimal 16-bit greyscale PNG writer for tests (stb cannot write 16-bit PNGs): zlib "stored"
// blocks, so no compressor is needed; CRC-32 and Adler-32 computed here.
#pragma once

#include <cstdint>
#include <fstream>
#include <string>
#include <vector>

namespace hgf::test {

inline uint32_t crc32(const uint8_t* p, size_t n, uint32_t c = 0xffffffffu) {
  for (size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
  }
  return c;
}

inline void write_png16(const std::string& path, int w, int h, const std::vector<uint16_t>& v) {
  std::vector<uint8_t> raw;  // filter byte 0 + big-endian samples per row
  for (int y = 0; y < h; ++y) {
    raw.push_back(0);
    for (int x = 0; x < w; ++x) {
      const uint16_t s = v[static_cast<size_t>(y * w + x)];
      raw.push_back(static_cast<uint8_t>(s >> 8));
      raw.push_back(static_cast<uint8_t>(s & 0xff));
    }
  }
  std::vector<uint8_t> z = {0x78, 0x01};
  for (size_t off = 0; off < raw.size() || off == 0;) {
    const size_t n = std::min<size_t>(65535, raw.size() - off);
    const bool last = off + n >= raw.size();
    z.push_back(last ? 1 : 0);
    z.push_back(static_cast<uint8_t>(n & 0xff));
    z.push_back(static_cast<uint8_t>(n >> 8));
    z.push_back(static_cast<uint8_t>(~n & 0xff));
    z.push_back(static_cast<uint8_t>((~n >> 8) & 0xff));
    z.insert(z.end(), raw.begin() + static_cast<long>(off),
             raw.begin() + static_cast<long>(off + n));
    off += n;
    if (last) break;
  }
  uint32_t a = 1, b = 0;
  for (uint8_t c : raw) a = (a + c) % 65521, b = (b + a) % 65521;
  const uint32_t adler = (b << 16) | a;
  for (int k = 3; k >= 0; --k) z.push_back(static_cast<uint8_t>(adler >> (8 * k)));
  std::ofstream f(path, std::ios::binary);
  auto be32 = [&](uint32_t x) {
    for (int k = 3; k >= 0; --k) f.put(static_cast<char>((x >> (8 * k)) & 0xff));
  };
  auto chunk = [&](const char* type, const std::vector<uint8_t>& data) {
    be32(static_cast<uint32_t>(data.size()));
    std::vector<uint8_t> td(type, type + 4);
    td.insert(td.end(), data.begin(), data.end());
    f.write(reinterpret_cast<const char*>(td.data()), static_cast<std::streamsize>(td.size()));
    be32(crc32(td.data(), td.size()) ^ 0xffffffffu);
  };
  f.write("\x89PNG\r\n\x1a\n", 8);
  std::vector<uint8_t> ihdr;
  for (uint32_t x : {static_cast<uint32_t>(w), static_cast<uint32_t>(h)})
    for (int k = 3; k >= 0; --k) ihdr.push_back(static_cast<uint8_t>(x >> (8 * k)));
  ihdr.insert(ihdr.end(), {16, 0, 0, 0, 0});  // 16-bit greyscale, deflate, no interlace
  chunk("IHDR", ihdr);
  chunk("IDAT", z);
  chunk("IEND", {});
}

}  // namespace hgf::test
