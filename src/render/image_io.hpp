// Image files: 8-bit RGB and 16-bit depth PNG (decoded here, the stream inflated once; palette,
// low-bit and interlaced PNGs and JPEG via stb_image), plus bilinear / nearest resampling of a
// square crop. Errors name the file.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "render/camera.hpp"
#include "render/raster.hpp"

namespace hgf::render {

// Every image reader checks the file before decoding it: a regular file within the size limit,
// an intact PNG (every chunk's CRC, IHDR to IEND) or JPEG (an end-of-image marker after the last
// scan), and the pixel count its header declares within core/limits.hpp; errors name the file.
Image load_rgb(const std::string& path);  // any 8-bit image stb decodes; grey is expanded to RGB

// An image file read and checked as above, not yet decoded: so that a frame's size is compared
// with its intrinsics from the header, before the pixels are allocated, and the file is read and
// checked once. `what` names the file in messages ("image file", "depth file").
struct ImageFile {
  std::string path, what, bytes;
  int width = 0, height = 0;  // as the header declares
  bool png = false;
  // A PNG's layout from IHDR and its image data (the IDAT chunks joined), so that decoding
  // inflates the stream once, checking it as it goes.
  int bit_depth = 0, color_type = 0;
  bool interlaced = false;
  std::string idat;
};
ImageFile read_image(const std::string& path, const std::string& what = "image file");
Image decode_rgb(const ImageFile& f);

struct DepthImage {
  int width = 0, height = 0;
  std::vector<float> metres;  // row-major; 0 = no measurement
};
// A single-channel 16-bit PNG of depth in `unit_m` metres per count (1e-3 = millimetres).
DepthImage load_depth_png16(const std::string& path, double unit_m = 1e-3);
DepthImage decode_depth_png16(const ImageFile& f, double unit_m);
// A 2-D float32/float64 NumPy array [H, W] of depth in metres (0 = no measurement).
DepthImage load_depth_npy(const std::string& path);
// By extension: ".png" (16-bit, `png_unit_m` metres per count) or ".npy" (metres); then
// validate_depth. Other extensions are an error. With `expected` (the intrinsics' width and
// height, and the file they came from), a depth image of another size is refused, a PNG from
// its header before it is decoded.
struct ExpectedSize {
  int width = 0, height = 0;
  std::string source;  // named in the message
};
DepthImage load_depth(const std::string& path, double png_unit_m = 1e-3,
                      const ExpectedSize* expected = nullptr);
// Every value finite, >= 0 and <= max_m (a larger value means the units are wrong, e.g.
// millimetres stored in a metres .npy), at least one pixel measured, and at most half of the
// measured pixels nearer than kMinPlausibleDepth (else the unit is wrong the other way). Errors
// name `where`.
inline constexpr double kMinPlausibleDepth = 0.01;  // m
void validate_depth(const DepthImage& d, const std::string& where, double max_m = 20.0);
// Writes a 16-bit single-channel PNG (deflate) of round(depth / unit_m), atomically; values
// beyond the 16-bit range are an error.
void write_depth_png16(const std::string& path, const DepthImage& d, double unit_m = 1e-3);

// The crop [x0, x0 + side) x [y0, y0 + side) of `img` resampled to size x size (bilinear; outside
// the image: black), and the same for depth (nearest neighbour, so no mixed-surface depths).
std::vector<uint8_t> crop_rgb(const Image& img, const CropBox& crop, int size);
std::vector<float> crop_depth(const DepthImage& d, const CropBox& crop, int size);
std::vector<uint8_t> crop_mask(const Image& mask, const CropBox& crop, int size, uint8_t label);

}  // namespace hgf::render
