#include "render/image_io.hpp"

#include <stb/stb_image.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <vector>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/limits.hpp"
#include "core/npy.hpp"

namespace hgf::render {

namespace {

uint32_t be32(const std::string& b, size_t at) {
  return (uint32_t{static_cast<uint8_t>(b[at])} << 24) |
         (uint32_t{static_cast<uint8_t>(b[at + 1])} << 16) |
         (uint32_t{static_cast<uint8_t>(b[at + 2])} << 8) |
         uint32_t{static_cast<uint8_t>(b[at + 3])};
}

// The bytes of a PNG's filtered scanlines: one filter byte per row plus the row's packed
// samples, for each of Adam7's seven passes when interlaced.
uint64_t png_raw_bytes(uint32_t w, uint32_t h, int bit_depth, int color_type, bool interlaced) {
  const int channels = color_type == 2 ? 3 : color_type == 4 ? 2 : color_type == 6 ? 4 : 1;
  auto rows = [&](uint64_t pw, uint64_t ph) {
    if (pw == 0 || ph == 0) return uint64_t{0};
    return ph * (1 + (pw * static_cast<uint64_t>(channels * bit_depth) + 7) / 8);
  };
  if (!interlaced) return rows(w, h);
  static constexpr int pass[7][4] = {{0, 0, 8, 8}, {4, 0, 8, 8}, {0, 4, 4, 8}, {2, 0, 4, 4},
                                     {0, 2, 2, 4}, {1, 0, 2, 2}, {0, 1, 1, 2}};
  uint64_t total = 0;
  for (const auto& p : pass) {
    const uint64_t pw = w > static_cast<uint32_t>(p[0]) ? (w - p[0] + p[2] - 1) / p[2] : 0;
    const uint64_t ph = h > static_cast<uint32_t>(p[1]) ? (h - p[1] + p[3] - 1) / p[3] : 0;
    total += rows(pw, ph);
  }
  return total;
}

// Inflates a PNG's image data and requires the stream to end, with its checksum, after exactly
// the scanline bytes the header implies: stb_image decodes a corrupt deflate stream whose chunk
// CRCs are right (the CRCs were computed over bad bytes) without a word. Into `out` when given
// (the filtered scanlines, `expected` bytes), else through a scratch buffer.
void inflate_png_stream(const std::string& idat, uint64_t expected, const std::string& path,
                        std::vector<uint8_t>* out) {
  z_stream z{};
  check(inflateInit(&z) == Z_OK, path, "cannot start zlib");
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(idat.data()));
  z.avail_in = static_cast<uInt>(idat.size());
  std::vector<Bytef> scratch(std::size_t{1} << 16);
  if (out) out->assign(static_cast<size_t>(expected) + 1, 0);  // one spare byte: a longer stream
  uint64_t produced = 0;
  int rc = Z_OK;
  while (rc == Z_OK && produced <= expected) {
    Bytef* dst = out ? out->data() + produced : scratch.data();
    const uint64_t room = out ? expected + 1 - produced : scratch.size();
    z.next_out = dst;
    z.avail_out = static_cast<uInt>(std::min<uint64_t>(room, uint64_t{1} << 30));
    const uInt before = z.avail_out;
    rc = inflate(&z, Z_NO_FLUSH);
    produced += before - z.avail_out;
    if (rc == Z_BUF_ERROR && z.avail_in == 0) break;  // input ended before the stream did
    if (out && produced > expected) break;
  }
  inflateEnd(&z);
  check(rc == Z_STREAM_END && produced == expected, path,
        rc == Z_STREAM_END || produced > expected
            ? "PNG image data holds " + std::string(produced > expected ? "more than " : "") +
                  std::to_string(produced) +
                  " bytes of scanlines, the "
                  "header implies " +
                  std::to_string(expected) + " (corrupt file)"
            : "PNG image data is not a valid deflate stream (corrupt file)");
  if (out) out->resize(static_cast<size_t>(expected));
}

// Undoes the five PNG row filters (None, Sub, Up, Average, Paeth; PNG spec 1.2, section 6) in
// place over `rows` scanlines of `row_bytes` sample bytes each, every one preceded by its
// filter byte; `bpp` is the bytes per complete pixel. Returns the unfiltered samples, rows
// packed without their filter bytes.
std::vector<uint8_t> unfilter_png(std::vector<uint8_t>& raw, size_t rows, size_t row_bytes,
                                  size_t bpp, const std::string& path) {
  std::vector<uint8_t> px(rows * row_bytes);
  const uint8_t* prev = nullptr;  // the row above, unfiltered (none for the first)
  for (size_t y = 0; y < rows; ++y) {
    const uint8_t filter = raw[y * (row_bytes + 1)];
    const uint8_t* in = raw.data() + y * (row_bytes + 1) + 1;
    uint8_t* cur = px.data() + y * row_bytes;
    check(filter <= 4, path,
          "PNG row " + std::to_string(y) + " has filter type " + std::to_string(filter) +
              " (0-4 exist; corrupt file)");
    for (size_t i = 0; i < row_bytes; ++i) {
      const int a = i >= bpp ? cur[i - bpp] : 0, b = prev ? prev[i] : 0,
                c = i >= bpp && prev ? prev[i - bpp] : 0;
      int pred = 0;
      switch (filter) {
        case 1:
          pred = a;
          break;
        case 2:
          pred = b;
          break;
        case 3:
          pred = (a + b) / 2;
          break;
        case 4: {
          const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
          pred = pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
          break;
        }
        default:
          break;
      }
      cur[i] = static_cast<uint8_t>(in[i] + pred);
    }
    prev = cur;
  }
  return px;
}

// Every chunk of a PNG inside the file and matching its CRC, from IHDR to IEND, and the image
// data a complete deflate stream of the header's size (stb_image decodes a corrupt or cut file
// without a word).
void check_png(ImageFile& e) {
  const std::string& b = e.bytes;
  const std::string& path = e.path;
  size_t pos = 8;
  bool first = true;
  std::string& idat = e.idat;
  while (true) {
    check(pos + 12 <= b.size(), path,
          "truncated PNG (no IEND chunk; the file ends at byte " + std::to_string(b.size()) + ")");
    const uint32_t len = be32(b, pos);
    const std::string type = b.substr(pos + 4, 4);
    check(len <= 0x7fffffffu && pos + 12 + len <= b.size(), path,
          "truncated PNG (chunk '" + type + "' at byte " + std::to_string(pos) +
              " runs past the end of the file)");
    check(!first || type == "IHDR", path, "not a valid PNG (the first chunk is not IHDR)");
    const auto crc = static_cast<uint32_t>(
        crc32(0, reinterpret_cast<const Bytef*>(b.data() + pos + 4), static_cast<uInt>(len + 4)));
    check(crc == be32(b, pos + 8 + len), path,
          "PNG chunk '" + type + "' at byte " + std::to_string(pos) +
              " fails its CRC (corrupt file)");
    if (type == "IHDR" && len >= 13) {
      e.bit_depth = static_cast<uint8_t>(b[pos + 16]);
      e.color_type = static_cast<uint8_t>(b[pos + 17]);
      e.interlaced = b[pos + 20] != 0;
    }
    if (type == "IDAT") idat.append(b, pos + 8, len);
    pos += 12 + len;
    if (type == "IEND") {
      check(!idat.empty(), path, "PNG has no image data (no IDAT chunk)");
      return;
    }
    first = false;
  }
}

// Walks a JPEG's markers from SOI to EOI: segments are skipped by their length, and a scan's
// entropy-coded data (which stuffs every 0xFF data byte as FF 00, and may hold restart markers
// FF D0-D7) runs to the next marker. A file that ends inside a segment or a scan is truncated;
// whatever follows EOI (a Motion Photo's video, a camera's trailer) is ignored.
void check_jpeg(const std::string& b, const std::string& path) {
  const size_t n = b.size();
  auto byte = [&](size_t i) { return static_cast<uint8_t>(b[i]); };
  size_t pos = 2;  // after SOI
  bool scanned = false;
  while (true) {
    // Fill bytes (FF FF ...) may precede a marker.
    while (pos < n && byte(pos) == 0xFF && pos + 1 < n && byte(pos + 1) == 0xFF) ++pos;
    check(pos + 1 < n, path,
          scanned ? "truncated JPEG (no end-of-image marker after the last scan)"
                  : "truncated JPEG (the file ends before its first scan)");
    check(byte(pos) == 0xFF, path,
          "not a valid JPEG (expected a marker at byte " + std::to_string(pos) + ")");
    const uint8_t m = byte(pos + 1);
    pos += 2;
    if (m == 0xD9) {
      check(scanned, path, "not a valid JPEG (end-of-image before any scan)");
      return;
    }
    if (m == 0x01 || (m >= 0xD0 && m <= 0xD7)) continue;  // markers without a length
    check(pos + 2 <= n, path, "truncated JPEG (a segment header runs past the end of the file)");
    const size_t len = (size_t{byte(pos)} << 8) | byte(pos + 1);
    check(len >= 2 && pos + len <= n, path,
          "truncated JPEG (the segment at byte " + std::to_string(pos - 2) +
              " runs past the end of the file)");
    pos += len;
    if (m != 0xDA) continue;
    scanned = true;
    // Entropy-coded data: up to the first marker that is not a stuffed byte or a restart.
    while (true) {
      check(pos + 1 < n, path, "truncated JPEG (no end-of-image marker after the last scan)");
      if (byte(pos) == 0xFF) {
        const uint8_t next = byte(pos + 1);
        if (next == 0x00 || (next >= 0xD0 && next <= 0xD7)) {
          pos += 2;
          continue;
        }
        if (next != 0xFF) break;  // a real marker: back to the segment loop
      }
      ++pos;
    }
  }
}

}  // namespace

// Reads an image file and checks it before anything is decoded: a regular file within the size
// limit, an intact PNG or JPEG container (other formats stb reads are taken as they are), and
// the size its header declares within the pixel limit.
ImageFile read_image(const std::string& path, const std::string& what) {
  fs::check_regular_file(path, what);
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  check(!ec, path, "cannot read the " + what + ": " + ec.message());
  check(size > 0, path, "the " + what + " is empty (0 bytes)");
  check(size <= limits::kMaxImageFileBytes, path,
        "the " + what + " is " + limits::format_bytes(static_cast<double>(size)) +
            ", above the limit of " +
            limits::format_bytes(static_cast<double>(limits::kMaxImageFileBytes)));
  ImageFile e;
  e.path = path;
  e.what = what;
  {
    std::ifstream in(path, std::ios::binary);
    check(in.good(), path, "cannot open the " + what);
    e.bytes.resize(static_cast<size_t>(size));
    in.read(e.bytes.data(), static_cast<std::streamsize>(size));
    check(in.gcount() == static_cast<std::streamsize>(size), path, "cannot read the " + what);
  }
  const auto& b = e.bytes;
  e.png = b.size() >= 8 && b.compare(0, 8, "\x89PNG\r\n\x1a\n", 8) == 0;
  if (e.png)
    check_png(e);
  else if (b.size() >= 3 && b.compare(0, 3, "\xFF\xD8\xFF", 3) == 0)
    check_jpeg(b, path);
  int n = 0;
  check(stbi_info_from_memory(reinterpret_cast<const stbi_uc*>(b.data()),
                              static_cast<int>(b.size()), &e.width, &e.height, &n) != 0,
        path,
        "cannot decode the " + what + ": not a PNG, JPEG or other image format stb reads (" +
            (stbi_failure_reason() ? stbi_failure_reason() : "unknown format") + ")");
  check(e.width > 0 && e.height > 0 && e.width <= limits::kMaxImageSide &&
            e.height <= limits::kMaxImageSide &&
            int64_t{e.width} * int64_t{e.height} <= limits::kMaxImagePixels,
        path,
        "the " + what + " declares " + std::to_string(e.width) + "x" + std::to_string(e.height) +
            " pixels, above the limit of " + std::to_string(limits::kMaxImagePixels) +
            " pixels and " + std::to_string(limits::kMaxImageSide) + " per side");
  return e;
}

namespace {

int png_channels(int color_type) {
  return color_type == 2 ? 3 : color_type == 4 ? 2 : color_type == 6 ? 4 : 1;
}

// The layouts decoded here, in one pass over the inflated stream: 8- or 16-bit grey, grey +
// alpha, RGB and RGBA, not interlaced (what cameras and our writers produce). Others (palette,
// fewer than 8 bits, Adam7) are checked by inflating the stream, then decoded by stb_image.
bool direct_png(const ImageFile& e) {
  return e.png && !e.interlaced && (e.bit_depth == 8 || e.bit_depth == 16) &&
         (e.color_type == 0 || e.color_type == 2 || e.color_type == 4 || e.color_type == 6);
}

uint64_t png_expected(const ImageFile& e) {
  return png_raw_bytes(static_cast<uint32_t>(e.width), static_cast<uint32_t>(e.height), e.bit_depth,
                       e.color_type, e.interlaced);
}

// The unfiltered samples of a direct_png file: rows of width x channels samples of
// bit_depth / 8 bytes each (16-bit samples big-endian, as stored).
std::vector<uint8_t> png_samples(const ImageFile& e) {
  std::vector<uint8_t> raw;
  inflate_png_stream(e.idat, png_expected(e), e.path, &raw);
  const size_t bpp = static_cast<size_t>(png_channels(e.color_type) * e.bit_depth / 8);
  return unfilter_png(raw, static_cast<size_t>(e.height), static_cast<size_t>(e.width) * bpp, bpp,
                      e.path);
}

}  // namespace

Image decode_rgb(const ImageFile& e) {
  Image img(e.width, e.height);
  if (direct_png(e)) {
    // As stb_image converts: grey is replicated, alpha dropped, 16 bits cut to their high byte.
    const auto px = png_samples(e);
    const int ch = png_channels(e.color_type), step = e.bit_depth / 8;
    const size_t n = static_cast<size_t>(e.width) * static_cast<size_t>(e.height);
    for (size_t i = 0; i < n; ++i) {
      const uint8_t* p = px.data() + i * static_cast<size_t>(ch * step);
      for (int c = 0; c < 3; ++c)
        img.rgb[3 * i + static_cast<size_t>(c)] = p[(ch >= 3 ? c : 0) * step];
    }
    return img;
  }
  if (e.png) inflate_png_stream(e.idat, png_expected(e), e.path, nullptr);
  int w = 0, h = 0, n = 0;
  std::unique_ptr<stbi_uc, void (*)(void*)> data(
      stbi_load_from_memory(reinterpret_cast<const stbi_uc*>(e.bytes.data()),
                            static_cast<int>(e.bytes.size()), &w, &h, &n, 3),
      stbi_image_free);
  check(data != nullptr, e.path,
        std::string("cannot decode image: ") +
            (stbi_failure_reason() ? stbi_failure_reason() : "unknown"));
  check(w == e.width && h == e.height, e.path, "the decoded size differs from the header's");
  std::copy(data.get(), data.get() + static_cast<size_t>(w) * static_cast<size_t>(h) * 3,
            img.rgb.begin());
  return img;
}

Image load_rgb(const std::string& path) {
  return decode_rgb(read_image(path, "image file"));
}

DepthImage decode_depth_png16(const ImageFile& e, double unit_m) {
  const auto& path = e.path;
  check(unit_m > 0 && std::isfinite(unit_m), path, "depth unit must be positive");
  check(e.png, path, "the depth file is not a PNG (a 16-bit single-channel PNG is expected)");
  check(e.bit_depth == 16, path, "depth PNG must be 16-bit single-channel (millimetres)");
  check(e.color_type == 0, path,
        "depth PNG must have one channel, found " + std::to_string(png_channels(e.color_type)));
  DepthImage d;
  d.width = e.width;
  d.height = e.height;
  d.metres.resize(static_cast<size_t>(e.width) * static_cast<size_t>(e.height));
  if (direct_png(e)) {
    const auto px = png_samples(e);
    for (size_t i = 0; i < d.metres.size(); ++i)
      d.metres[i] = static_cast<float>((uint32_t{px[2 * i]} << 8 | px[2 * i + 1]) * unit_m);
    return d;
  }
  inflate_png_stream(e.idat, png_expected(e), path, nullptr);  // interlaced: stb decodes it
  const auto* bytes = reinterpret_cast<const stbi_uc*>(e.bytes.data());
  const int len = static_cast<int>(e.bytes.size());
  int w = 0, h = 0, n = 0;
  std::unique_ptr<stbi_us, void (*)(void*)> data(
      stbi_load_16_from_memory(bytes, len, &w, &h, &n, 1), stbi_image_free);
  check(data != nullptr, path,
        std::string("cannot decode depth PNG: ") +
            (stbi_failure_reason() ? stbi_failure_reason() : "unknown"));
  check(w == e.width && h == e.height, path, "the decoded size differs from the header's");
  for (size_t i = 0; i < d.metres.size(); ++i)
    d.metres[i] = static_cast<float>(data.get()[i] * unit_m);
  return d;
}

DepthImage load_depth_png16(const std::string& path, double unit_m) {
  return decode_depth_png16(read_image(path, "depth file"), unit_m);
}

DepthImage load_depth_npy(const std::string& path) {
  const auto a = npy::read_npy(path);
  check(a.dtype == "f4" || a.dtype == "f8", path,
        "depth .npy must be float32 or float64 metres, found dtype '" + a.dtype + "'");
  check(a.shape.size() == 2, path,
        "depth .npy must be 2-D [H, W], found " + std::to_string(a.shape.size()) + " dimensions");
  check(a.shape[0] > 0 && a.shape[1] > 0 && a.shape[0] <= 32768 && a.shape[1] <= 32768, path,
        "depth .npy size is out of range");
  DepthImage d;
  d.height = static_cast<int>(a.shape[0]);
  d.width = static_cast<int>(a.shape[1]);
  d.metres.assign(a.data.begin(), a.data.end());
  return d;
}

DepthImage load_depth(const std::string& path, double png_unit_m, const ExpectedSize* expected) {
  const auto ext = std::filesystem::path(path).extension().string();
  const auto check_size = [&](int w, int h) {
    if (expected)
      check(w == expected->width && h == expected->height, path,
            "the depth image is " + std::to_string(w) + "x" + std::to_string(h) + " but " +
                expected->source + " is for " + std::to_string(expected->width) + "x" +
                std::to_string(expected->height));
  };
  DepthImage d;
  if (ext == ".png" || ext == ".PNG") {
    const auto file = read_image(path, "depth file");
    check_size(file.width, file.height);
    d = decode_depth_png16(file, png_unit_m);
  } else if (ext == ".npy") {
    d = load_depth_npy(path);
  } else {
    throw Error(path + ": unknown depth format '" + ext +
                "' (expected a 16-bit .png in millimetres or a float .npy in metres)");
  }
  check_size(d.width, d.height);
  validate_depth(d, path);
  return d;
}

void validate_depth(const DepthImage& d, const std::string& where, double max_m) {
  check(d.width > 0 && d.height > 0 &&
            d.metres.size() == static_cast<size_t>(d.width) * static_cast<size_t>(d.height),
        where, "depth image is empty");
  size_t measured = 0, near = 0;
  // The message (and its pixel text) is built only for the pixel that fails.
  auto px = [&](size_t i) {
    return "pixel (" + std::to_string(i % static_cast<size_t>(d.width)) + ", " +
           std::to_string(i / static_cast<size_t>(d.width)) + ")";
  };
  for (size_t i = 0; i < d.metres.size(); ++i) {
    const float z = d.metres[i];
    if (!std::isfinite(z)) throw Error(where + ": depth is not finite at " + px(i));
    if (z < 0)
      throw Error(where + ": depth is negative at " + px(i) + " (" + std::to_string(z) + " m)");
    if (z > max_m)
      throw Error(where + ": depth " + std::to_string(z) + " m at " + px(i) + " exceeds " +
                  std::to_string(max_m) +
                  " m: wrong units? (.npy must be metres, .png counts of --depth-unit metres)");
    measured += z > 0;
    near += z > 0 && z < kMinPlausibleDepth;
  }
  check(measured > 0, where, "depth has no measurement (every pixel is 0)");
  // Depth cameras measure from about 0.1 m: a frame whose typical depth is below 1 cm is in the
  // wrong unit (an .npy in millimetres divided once too often, --depth-unit off by 1000).
  check(2 * near <= measured, where,
        std::to_string(near) + " of the " + std::to_string(measured) +
            " measured pixels are nearer than " + format_number(kMinPlausibleDepth) +
            " m: wrong units? (.npy must be metres, .png counts of --depth-unit metres)");
}

void write_depth_png16(const std::string& path, const DepthImage& d, double unit_m) {
  check(unit_m > 0 && std::isfinite(unit_m), path, "depth unit must be positive");
  std::vector<uint8_t> raw;  // per row: filter byte 0, then big-endian 16-bit samples
  raw.reserve(static_cast<size_t>(d.height) * (2 * static_cast<size_t>(d.width) + 1));
  for (int y = 0; y < d.height; ++y) {
    raw.push_back(0);
    for (int x = 0; x < d.width; ++x) {
      const double c = std::round(
          d.metres[static_cast<size_t>(y) * static_cast<size_t>(d.width) + static_cast<size_t>(x)] /
          unit_m);
      check(std::isfinite(c) && c >= 0 && c <= 65535, path,
            "depth at (" + std::to_string(x) + ", " + std::to_string(y) +
                ") does not fit a 16-bit PNG at this unit");
      const auto s = static_cast<uint16_t>(c);
      raw.push_back(static_cast<uint8_t>(s >> 8));
      raw.push_back(static_cast<uint8_t>(s & 0xff));
    }
  }
  uLongf zn = compressBound(static_cast<uLong>(raw.size()));
  std::vector<uint8_t> z(zn);
  check(compress2(z.data(), &zn, raw.data(), static_cast<uLong>(raw.size()), 6) == Z_OK, path,
        "zlib compression failed");
  z.resize(zn);
  std::string out("\x89PNG\r\n\x1a\n", 8);
  auto be32 = [&](std::string& s, uint32_t x) {
    for (int k = 3; k >= 0; --k) s.push_back(static_cast<char>((x >> (8 * k)) & 0xff));
  };
  auto chunk = [&](const char* type, const std::vector<uint8_t>& data) {
    be32(out, static_cast<uint32_t>(data.size()));
    std::string td(type, 4);
    td.append(data.begin(), data.end());
    out += td;
    be32(out, static_cast<uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(td.data()),
                                          static_cast<uInt>(td.size()))));
  };
  std::vector<uint8_t> ihdr;
  for (uint32_t x : {static_cast<uint32_t>(d.width), static_cast<uint32_t>(d.height)})
    for (int k = 3; k >= 0; --k) ihdr.push_back(static_cast<uint8_t>(x >> (8 * k)));
  ihdr.insert(ihdr.end(), {16, 0, 0, 0, 0});  // 16-bit greyscale, deflate, no interlace
  chunk("IHDR", ihdr);
  chunk("IDAT", z);
  chunk("IEND", {});
  fs::write_file_atomic(path, out);
}

std::vector<uint8_t> crop_rgb(const Image& img, const CropBox& crop, int size) {
  std::vector<uint8_t> out(static_cast<size_t>(size) * static_cast<size_t>(size) * 3, 0);
  const double step = crop.side / size;
  for (int r = 0; r < size; ++r)
    for (int c = 0; c < size; ++c) {
      // Pixel centres: u = x + 0.5 in continuous coordinates.
      const double u = crop.x0 + (c + 0.5) * step - 0.5, v = crop.y0 + (r + 0.5) * step - 0.5;
      if (u < -0.5 || v < -0.5 || u > img.width - 0.5 || v > img.height - 0.5) continue;
      const int x0 = std::clamp(static_cast<int>(std::floor(u)), 0, img.width - 1);
      const int y0 = std::clamp(static_cast<int>(std::floor(v)), 0, img.height - 1);
      const int x1 = std::min(x0 + 1, img.width - 1), y1 = std::min(y0 + 1, img.height - 1);
      const double a = std::clamp(u - x0, 0.0, 1.0), b = std::clamp(v - y0, 0.0, 1.0);
      for (int ch = 0; ch < 3; ++ch) {
        auto px = [&](int x, int y) {
          return img.rgb[static_cast<size_t>((y * img.width + x) * 3 + ch)];
        };
        const double val = (1 - a) * (1 - b) * px(x0, y0) + a * (1 - b) * px(x1, y0) +
                           (1 - a) * b * px(x0, y1) + a * b * px(x1, y1);
        out[static_cast<size_t>((r * size + c) * 3 + ch)] =
            static_cast<uint8_t>(std::lround(std::clamp(val, 0.0, 255.0)));
      }
    }
  return out;
}

namespace {
template <class T, class F>
std::vector<T> crop_nearest(int w, int h, const CropBox& crop, int size, F value) {
  std::vector<T> out(static_cast<size_t>(size) * static_cast<size_t>(size), T{});
  const double step = crop.side / size;
  for (int r = 0; r < size; ++r)
    for (int c = 0; c < size; ++c) {
      const auto x = static_cast<int>(std::floor(crop.x0 + (c + 0.5) * step));
      const auto y = static_cast<int>(std::floor(crop.y0 + (r + 0.5) * step));
      if (x < 0 || y < 0 || x >= w || y >= h) continue;
      out[static_cast<size_t>(r * size + c)] = value(x, y);
    }
  return out;
}
}  // namespace

std::vector<float> crop_depth(const DepthImage& d, const CropBox& crop, int size) {
  return crop_nearest<float>(d.width, d.height, crop, size, [&](int x, int y) {
    return d.metres[static_cast<size_t>(y * d.width + x)];
  });
}

std::vector<uint8_t> crop_mask(const Image& m, const CropBox& crop, int size, uint8_t label) {
  return crop_nearest<uint8_t>(m.width, m.height, crop, size, [&](int x, int y) {
    return static_cast<uint8_t>(m.rgb[static_cast<size_t>((y * m.width + x) * 3)] > 127 ? label
                                                                                        : 0);
  });
}

}  // namespace hgf::render
