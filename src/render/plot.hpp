// Line charts drawn by the project (Cairo): training curves now, EMD histograms and the like
// later. Axes with ticks and labels, one colour per series, a legend; PNG written atomically.
#pragma once

#include <array>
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

// Non-finite points (and non-positive ones on a log axis) are skipped.
void line_plot(const std::string& path, const std::vector<Series>& series, const PlotOptions& o);

}  // namespace hgf::render
