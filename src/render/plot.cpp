#include "render/plot.hpp"

#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "render/raster.hpp"

namespace hgf::render {

namespace {
// Round tick spacing (1, 2, 5 x 10^k) giving about n ticks over [lo, hi].
double nice_step(double lo, double hi, int n) {
  const double raw = (hi - lo) / std::max(1, n);
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (raw <= m * p) return m * p;
  return 10 * p;
}
}  // namespace

std::vector<double> axis_ticks(double lo, double hi, int n) {
  std::vector<double> t;
  if (!(std::isfinite(lo) && std::isfinite(hi) && hi > lo)) return t;
  const double step = nice_step(lo, hi, n);
  // k · step, not a running sum (which drifts), from the first multiple at or above lo; k = 0
  // gives +0, where ceil(lo / step) · step of a slightly negative lo is -0 and prints "-0".
  for (auto k = static_cast<int64_t>(std::ceil(lo / step));
       static_cast<double>(k) * step <= hi + 1e-9 * step; ++k)
    t.push_back(static_cast<double>(k) * step);
  return t;
}

void line_plot(const std::string& path, const std::vector<Series>& series, const PlotOptions& o) {
  auto fy = [&](double v) { return o.log_y ? std::log10(v) : v; };
  auto ok = [&](double x, double y) {
    return std::isfinite(x) && std::isfinite(y) && (!o.log_y || y > 0);
  };
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const auto& s : series) {
    check(s.x.size() == s.y.size(), "line_plot",
          "series '" + s.label + "' has x and y of different lengths");
    for (size_t i = 0; i < s.x.size(); ++i)
      if (ok(s.x[i], s.y[i])) {
        x0 = std::min(x0, s.x[i]);
        x1 = std::max(x1, s.x[i]);
        y0 = std::min(y0, fy(s.y[i]));
        y1 = std::max(y1, fy(s.y[i]));
      }
  }
  if (!std::isfinite(x0)) x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  if (x1 <= x0) x1 = x0 + 1;
  if (y1 <= y0) y1 = y0 + 1;
  const double pad = 0.05 * (y1 - y0);
  y0 -= pad;
  y1 += pad;
  const double L = 80, R = 20, T = 40, B = 55, W = o.width - L - R, H = o.height - T - B;
  // Owned, so an error below (e.g. an unwritable output path) frees the surface too.
  const std::unique_ptr<cairo_surface_t, void (*)(cairo_surface_t*)> surface(
      cairo_image_surface_create(CAIRO_FORMAT_RGB24, o.width, o.height), cairo_surface_destroy);
  cairo_surface_t* surf = surface.get();
  std::unique_ptr<cairo_t, void (*)(cairo_t*)> context(cairo_create(surf), cairo_destroy);
  cairo_t* cr = context.get();
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  auto px = [&](double x) { return L + (x - x0) / (x1 - x0) * W; };
  auto py = [&](double y) { return T + H - (y - y0) / (y1 - y0) * H; };
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, 12);
  cairo_set_line_width(cr, 1);
  // Ticks and grid.
  auto text = [&](double x, double y, const std::string& s, double ax, double ay) {
    cairo_text_extents_t e;
    cairo_text_extents(cr, s.c_str(), &e);
    cairo_move_to(cr, x - ax * e.width, y + ay * e.height);
    cairo_show_text(cr, s.c_str());
  };
  char buf[64];
  for (const double x : axis_ticks(x0, x1, 6)) {
    cairo_set_source_rgb(cr, 0.9, 0.9, 0.9);
    cairo_move_to(cr, px(x), T);
    cairo_line_to(cr, px(x), T + H);
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    std::snprintf(buf, sizeof buf, "%g", x);
    text(px(x), T + H + 16, buf, 0.5, 0.0);
  }
  for (const double y : axis_ticks(y0, y1, 5)) {
    cairo_set_source_rgb(cr, 0.9, 0.9, 0.9);
    cairo_move_to(cr, L, py(y));
    cairo_line_to(cr, L + W, py(y));
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    std::snprintf(buf, sizeof buf, "%g", o.log_y ? std::pow(10.0, y) : y);
    text(L - 6, py(y), buf, 1.0, 0.35);
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_rectangle(cr, L, T, W, H);
  cairo_stroke(cr);
  cairo_set_font_size(cr, 14);
  text(L + W / 2, 24, o.title, 0.5, 0.0);
  cairo_set_font_size(cr, 12);
  text(L + W / 2, o.height - 12.0, o.xlabel, 0.5, 0.0);
  cairo_save(cr);
  cairo_move_to(cr, 18, T + H / 2);
  cairo_rotate(cr, -M_PI / 2);
  cairo_text_extents_t e;
  cairo_text_extents(cr, o.ylabel.c_str(), &e);
  cairo_rel_move_to(cr, -e.width / 2, 0);
  cairo_show_text(cr, o.ylabel.c_str());
  cairo_restore(cr);
  // Every series first, then the legend on an opaque box over them: drawn in between, a later
  // series crossed the earlier entries (training curves run through the top-right corner).
  cairo_set_line_width(cr, 1.6);
  for (size_t k = 0; k < series.size(); ++k) {
    const auto c = palette(static_cast<int64_t>(k));
    cairo_set_source_rgb(cr, c[0] / 255.0, c[1] / 255.0, c[2] / 255.0);
    bool pen = false;
    const auto& s = series[k];
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!ok(s.x[i], s.y[i])) {
        pen = false;
        continue;
      }
      if (pen)
        cairo_line_to(cr, px(s.x[i]), py(fy(s.y[i])));
      else
        cairo_move_to(cr, px(s.x[i]), py(fy(s.y[i])));
      pen = true;
    }
    if (s.x.size() == 1 && ok(s.x[0], s.y[0]))
      cairo_arc(cr, px(s.x[0]), py(fy(s.y[0])), 3, 0, 2 * M_PI);
    cairo_stroke(cr);
  }
  if (!series.empty()) {
    // The legend's right edge sits inside the frame whatever its labels' widths.
    double label_w = 0;
    for (const auto& s : series) {
      cairo_text_extents_t le;
      cairo_text_extents(cr, s.label.c_str(), &le);
      label_w = std::max(label_w, le.x_advance);
    }
    const double lx = L + W - 8 - label_w - 32;  // the legend's line starts here
    const double box_top = T + 4, box_h = 16.0 * static_cast<double>(series.size()) + 2;
    cairo_rectangle(cr, lx - 6, box_top, L + W - 4 - (lx - 6), box_h);
    cairo_set_source_rgb(cr, 1, 1, 1);
    cairo_fill_preserve(cr);
    cairo_set_source_rgb(cr, 0.8, 0.8, 0.8);
    cairo_set_line_width(cr, 1);
    cairo_stroke(cr);
    cairo_set_line_width(cr, 1.6);
    for (size_t k = 0; k < series.size(); ++k) {
      const auto c = palette(static_cast<int64_t>(k));
      const double ly = T + 12 + 16.0 * static_cast<double>(k);
      cairo_set_source_rgb(cr, c[0] / 255.0, c[1] / 255.0, c[2] / 255.0);
      cairo_move_to(cr, lx, ly);
      cairo_line_to(cr, lx + 25, ly);
      cairo_stroke(cr);
      cairo_set_source_rgb(cr, 0, 0, 0);
      text(lx + 32, ly, series[k].label, 0.0, 0.35);
    }
  }
  context.reset();
  cairo_surface_flush(surf);
  fs::atomic_write(path, [&](const std::string& tmp) {
    check(cairo_surface_write_to_png(surf, tmp.c_str()) == CAIRO_STATUS_SUCCESS, path,
          "cannot write the PNG");
  });
}

void draw_text(Image& img, const std::vector<TextLabel>& labels) {
  if (img.width <= 0 || img.height <= 0 || labels.empty()) return;
  // Round-trip through a Cairo surface (BGRx in native byte order) over the image's pixels.
  const std::unique_ptr<cairo_surface_t, void (*)(cairo_surface_t*)> surface(
      cairo_image_surface_create(CAIRO_FORMAT_RGB24, img.width, img.height), cairo_surface_destroy);
  cairo_surface_t* surf = surface.get();
  check(cairo_surface_status(surf) == CAIRO_STATUS_SUCCESS, "draw_text", "cannot create a surface");
  cairo_surface_flush(surf);
  unsigned char* data = cairo_image_surface_get_data(surf);
  const int stride = cairo_image_surface_get_stride(surf);
  for (int yy = 0; yy < img.height; ++yy) {
    auto* row = reinterpret_cast<uint32_t*>(data + static_cast<ptrdiff_t>(yy) * stride);
    for (int xx = 0; xx < img.width; ++xx) {
      const uint8_t* p = &img.rgb[(static_cast<size_t>(yy) * img.width + xx) * 3];
      row[xx] = (uint32_t{p[0]} << 16) | (uint32_t{p[1]} << 8) | p[2];
    }
  }
  cairo_surface_mark_dirty(surf);
  {
    std::unique_ptr<cairo_t, void (*)(cairo_t*)> context(cairo_create(surf), cairo_destroy);
    cairo_t* cr = context.get();
    cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
    for (const auto& l : labels) {
      cairo_set_font_size(cr, l.size);
      cairo_set_source_rgb(cr, l.color[0] / 255.0, l.color[1] / 255.0, l.color[2] / 255.0);
      cairo_move_to(cr, l.x, l.y);
      cairo_show_text(cr, l.text.c_str());
    }
  }
  cairo_surface_flush(surf);
  for (int yy = 0; yy < img.height; ++yy) {
    const auto* row = reinterpret_cast<const uint32_t*>(data + static_cast<ptrdiff_t>(yy) * stride);
    for (int xx = 0; xx < img.width; ++xx) {
      uint8_t* p = &img.rgb[(static_cast<size_t>(yy) * img.width + xx) * 3];
      p[0] = static_cast<uint8_t>(row[xx] >> 16);
      p[1] = static_cast<uint8_t>(row[xx] >> 8);
      p[2] = static_cast<uint8_t>(row[xx]);
    }
  }
}

}  // namespace hgf::render
