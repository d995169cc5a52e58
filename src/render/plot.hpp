// Line charts drawn by the project (Cairo): training curves now, EMD histograms and the like
// later. Axes with ticks and labels, one colour per series, a legend; PNG written atomically.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace hgf::render {

struct Series {
  std::string label;
  std::vector<double> x, y;
};

struct PlotOptions {
  std::string title, xlabel, ylabel;
  bool log_y = false;
  int width = 800, height = 480;
};

// Where line_plot puts an axis's ticks over [lo, hi]: the multiples k · step inside it of a round
// step (1, 2, 5 × 10^k) giving about n ticks; zero is +0 (labelled "0", never "-0"). Empty
// unless lo < hi, both finite.
std::vector<double> axis_ticks(double lo, double hi, int n);

// Non-finite points (and non-positive ones on a log axis) are skipped.
void line_plot(const std::string& path, const std::vector<Series>& series, const PlotOptions& o);

struct Image;
// Text (Cairo, sans-serif, `size` pixels) with its baseline-left corner at pixel (x, y).
struct TextLabel {
  double x = 0, y = 0;
  std::string text;
  double size = 12;
  std::array<uint8_t, 3> color{0, 0, 0};
};
// Draws labels onto a rasterised image (filmstrips, panels), all in one pass over its pixels.
void draw_text(Image& img, const std::vector<TextLabel>& labels);

}  // namespace hgf::render
