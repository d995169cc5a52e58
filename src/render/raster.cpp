#include "render/raster.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.hpp"
#include "core/fs.hpp"

#include <stb/stb_image_write.h>

namespace hgf::render {

namespace {

using D3 = std::array<double, 3>;
D3 sub(D3 a, D3 b) {
  return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}
D3 crs(D3 a, D3 b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double dt(D3 a, D3 b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
D3 nrm(D3 a) {
  const double n = std::sqrt(dt(a, a));
  return n > 0 ? D3{a[0] / n, a[1] / n, a[2] / n} : a;
}

}  // namespace

Image::Image(int w, int h, std::array<uint8_t, 3> bg)
    : width(w), height(h), rgb(static_cast<size_t>(w * h * 3)) {
  for (size_t i = 0; i < rgb.size(); i += 3)
    std::copy(bg.begin(), bg.end(), rgb.begin() + static_cast<long>(i));
}

void Image::set(int x, int y, std::array<uint8_t, 3> c) {
  if (x < 0 || y < 0 || x >= width || y >= height) return;
  std::copy(c.begin(), c.end(), rgb.begin() + static_cast<long>((y * width + x) * 3));
}

void draw(Image& img, const Mesh& mesh, const View& view, int x0, int y0, int w, int h) {
  const D3 fwd = nrm(sub(view.target, view.eye));
  const D3 right = nrm(crs(fwd, view.up));
  const D3 up = crs(right, fwd);
  const double s = h / (2 * view.extent);
  std::vector<std::array<double, 3>> p(mesh.vertices.size());  // pixel x, y, depth
  for (size_t i = 0; i < p.size(); ++i) {
    const D3 d = sub(mesh.vertices[i], view.target);
    p[i] = {x0 + w / 2.0 + s * dt(d, right), y0 + h / 2.0 - s * dt(d, up), dt(d, fwd)};
  }
  std::vector<double> z(static_cast<size_t>(w * h), std::numeric_limits<double>::infinity());
  const D3 light = nrm({-fwd[0] + 0.3 * up[0], -fwd[1] + 0.3 * up[1], -fwd[2] + 0.3 * up[2]});
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& t = mesh.faces[f];
    const D3 a = mesh.vertices[static_cast<size_t>(t[0])],
             b = mesh.vertices[static_cast<size_t>(t[1])],
             c = mesh.vertices[static_cast<size_t>(t[2])];
    const D3 n = nrm(crs(sub(b, a), sub(c, a)));
    const bool front = dt(n, fwd) < 0;
    const double lam = front ? 0.35 + 0.65 * std::max(0.0, dt(n, light)) : 0.2;
    const auto base =
        f < mesh.face_colors.size() ? mesh.face_colors[f] : std::array<uint8_t, 3>{200, 200, 200};
    std::array<uint8_t, 3> col{};
    for (int k = 0; k < 3; ++k)
      col[static_cast<size_t>(k)] =
          static_cast<uint8_t>(std::min(255.0, base[static_cast<size_t>(k)] * lam));
    const auto &P0 = p[static_cast<size_t>(t[0])], &P1 = p[static_cast<size_t>(t[1])],
               &P2 = p[static_cast<size_t>(t[2])];
    const int xmin = std::max(x0, static_cast<int>(std::floor(std::min({P0[0], P1[0], P2[0]}))));
    const int xmax =
        std::min(x0 + w - 1, static_cast<int>(std::ceil(std::max({P0[0], P1[0], P2[0]}))));
    const int ymin = std::max(y0, static_cast<int>(std::floor(std::min({P0[1], P1[1], P2[1]}))));
    const int ymax =
        std::min(y0 + h - 1, static_cast<int>(std::ceil(std::max({P0[1], P1[1], P2[1]}))));
    const double area = (P1[0] - P0[0]) * (P2[1] - P0[1]) - (P2[0] - P0[0]) * (P1[1] - P0[1]);
    if (std::abs(area) < 1e-12) continue;
    for (int y = ymin; y <= ymax; ++y)
      for (int x = xmin; x <= xmax; ++x) {
        const double px = x + 0.5, py = y + 0.5;
        const double w0 = ((P1[0] - px) * (P2[1] - py) - (P2[0] - px) * (P1[1] - py)) / area;
        const double w1 = ((P2[0] - px) * (P0[1] - py) - (P0[0] - px) * (P2[1] - py)) / area;
        const double w2 = 1 - w0 - w1;
        if (w0 < 0 || w1 < 0 || w2 < 0) continue;
        const double depth = w0 * P0[2] + w1 * P1[2] + w2 * P2[2];
        double& zb = z[static_cast<size_t>((y - y0) * w + (x - x0))];
        if (depth < zb) {
          zb = depth;
          img.set(x, y, col);
        }
      }
  }
}

void draw_line(Image& img, double x0, double y0, double x1, double y1, std::array<uint8_t, 3> c,
               int thickness) {
  if (!std::isfinite(x0) || !std::isfinite(y0) || !std::isfinite(x1) || !std::isfinite(y1)) return;
  const double len = std::max(std::abs(x1 - x0), std::abs(y1 - y0));
  if (len > 1e5) return;  // a point far behind the camera projects to nonsense; skip it
  const int steps = std::max(1, static_cast<int>(std::ceil(len)));
  const int r = thickness / 2;
  for (int i = 0; i <= steps; ++i) {
    const double a = static_cast<double>(i) / steps;
    const int x = static_cast<int>(std::lround(x0 + a * (x1 - x0)));
    const int y = static_cast<int>(std::lround(y0 + a * (y1 - y0)));
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) img.set(x + dx, y + dy, c);
  }
}

std::array<uint8_t, 3> palette(int64_t i) {
  static const std::array<std::array<uint8_t, 3>, 17> c = {{{228, 26, 28},
                                                            {255, 127, 0},
                                                            {255, 217, 47},
                                                            {55, 126, 184},
                                                            {100, 170, 230},
                                                            {160, 205, 250},
                                                            {77, 175, 74},
                                                            {130, 210, 120},
                                                            {190, 240, 170},
                                                            {152, 78, 163},
                                                            {195, 130, 205},
                                                            {230, 190, 235},
                                                            {166, 86, 40},
                                                            {205, 140, 95},
                                                            {240, 195, 160},
                                                            {247, 200, 180},
                                                            {200, 180, 170}}};
  return c[static_cast<size_t>(((i % 17) + 17) % 17)];
}

void write_png(const std::string& path, const Image& img) {
  fs::atomic_write(path, [&](const std::string& tmp) {
    check(stbi_write_png(tmp.c_str(), img.width, img.height, 3, img.rgb.data(), img.width * 3) != 0,
          path, "cannot write PNG");
  });
}

void blit(Image& dst, const Image& src, int x0, int y0) {
  for (int y = 0; y < src.height; ++y)
    for (int x = 0; x < src.width; ++x) {
      const size_t p =
          3 * (static_cast<size_t>(y) * static_cast<size_t>(src.width) + static_cast<size_t>(x));
      dst.set(x0 + x, y0 + y, {src.rgb[p], src.rgb[p + 1], src.rgb[p + 2]});
    }
}

}  // namespace hgf::render
