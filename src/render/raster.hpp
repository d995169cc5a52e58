// render/: a small software rasteriser (z-buffer, flat Lambert shading) for the pictures the
// project draws itself (hand poses, grasps, reports), and PNG output through stb. Torch-free.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace hgf::render {

struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // row-major, 3 bytes per pixel
  Image(int w, int h, std::array<uint8_t, 3> bg = {255, 255, 255});
  void set(int x, int y, std::array<uint8_t, 3> c);
};

// Orthographic camera looking from `eye` towards `target`; `up` fixes the roll; `extent` is the
// half-height of the view in scene units.
struct View {
  std::array<double, 3> eye{0, 0, 1}, target{0, 0, 0}, up{0, 1, 0};
  double extent = 0.1;
};

struct Mesh {
  std::vector<std::array<double, 3>> vertices;
  std::vector<std::array<int64_t, 3>> faces;        // counter-clockwise seen from outside
  std::vector<std::array<uint8_t, 3>> face_colors;  // one per face
};

// Draws `mesh` into the sub-rectangle [x0, x0 + w) x [y0, y0 + h) of `img` (z-buffered within
// the call). Back faces are drawn darker, so open or inverted meshes are visible as such.
void draw(Image& img, const Mesh& mesh, const View& view, int x0, int y0, int w, int h);

// Straight line between pixel positions (clipped to the image), `thickness` pixels wide.
void draw_line(Image& img, double x0, double y0, double x1, double y1, std::array<uint8_t, 3> c,
               int thickness = 1);

// A fixed, distinguishable colour for label i (regions, grasp types...).
std::array<uint8_t, 3> palette(int64_t i);

// Copies `src` into `dst` with its top-left corner at (x0, y0) (clipped).
void blit(Image& dst, const Image& src, int x0, int y0);

// Writes a PNG atomically; throws hgf::Error naming the path on failure.
void write_png(const std::string& path, const Image& img);

}  // namespace hgf::render
