#include "render/image_io.hpp"

#include <stb/stb_image.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>

#include "core/error.hpp"

namespace hgf::render {

Image load_rgb(const std::string& path) {
  check(std::filesystem::is_regular_file(path), path, "image file does not exist");
  int w = 0, h = 0, n = 0;
  std::unique_ptr<unsigned char, void (*)(void*)> data(stbi_load(path.c_str(), &w, &h, &n, 3),
                                                       stbi_image_free);
  check(data != nullptr, path,
        std::string("cannot decode image: ") +
            (stbi_failure_reason() ? stbi_failure_reason() : "unknown"));
  check(w > 0 && h > 0 && w <= 32768 && h <= 32768, path, "image size is out of range");
  Image img(w, h);
  std::copy(data.get(), data.get() + static_cast<size_t>(w) * static_cast<size_t>(h) * 3,
            img.rgb.begin());
  return img;
}

DepthImage load_depth_png16(const std::string& path, double unit_m) {
  check(std::filesystem::is_regular_file(path), path, "depth file does not exist");
  check(unit_m > 0 && std::isfinite(unit_m), path, "depth unit must be positive");
  int w = 0, h = 0, n = 0;
  check(stbi_is_16_bit(path.c_str()) != 0, path,
        "depth PNG must be 16-bit single-channel (millimetres)");
  std::unique_ptr<stbi_us, void (*)(void*)> data(stbi_load_16(path.c_str(), &w, &h, &n, 1),
                                                 stbi_image_free);
  check(data != nullptr, path,
        std::string("cannot decode depth PNG: ") +
            (stbi_failure_reason() ? stbi_failure_reason() : "unknown"));
  check(n == 1, path, "depth PNG must have one channel, found " + std::to_string(n));
  DepthImage d;
  d.width = w;
  d.height = h;
  d.metres.resize(static_cast<size_t>(w) * static_cast<size_t>(h));
  for (size_t i = 0; i < d.metres.size(); ++i)
    d.metres[i] = static_cast<float>(data.get()[i] * unit_m);
  return d;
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
