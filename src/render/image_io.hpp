// Image files: 8-bit RGB (PNG/JPEG via stb_image) and 16-bit depth PNG, plus bilinear / nearest
// resampling of a square crop. Errors name the file.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "render/camera.hpp"
#include "render/raster.hpp"

namespace hgf::render {

Image load_rgb(const std::string& path);  // any 8-bit image stb decodes; grey is expanded to RGB

struct DepthImage {
  int width = 0, height = 0;
  std::vector<float> metres;  // row-major; 0 = no measurement
};
// A single-channel 16-bit PNG of depth in `unit_m` metres per count (1e-3 = millimetres).
DepthImage load_depth_png16(const std::string& path, double unit_m = 1e-3);

// The crop [x0, x0 + side) x [y0, y0 + side) of `img` resampled to size x size (bilinear; outside
// the image: black), and the same for depth (nearest neighbour, so no mixed-surface depths).
std::vector<uint8_t> crop_rgb(const Image& img, const CropBox& crop, int size);
std::vector<float> crop_depth(const DepthImage& d, const CropBox& crop, int size);
std::vector<uint8_t> crop_mask(const Image& mask, const CropBox& crop, int size, uint8_t label);

}  // namespace hgf::render
