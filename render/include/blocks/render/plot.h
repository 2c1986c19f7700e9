// A small CPU line plot for reports: empirical CDFs of errors.
#pragma once

#include <string>
#include <vector>

#include "blocks/render/renderer.h"

namespace blocks::render {

struct CdfSeries {
  std::string label;
  std::vector<double> values;  // any order
  Rgb colour{0, 0, 0};
};

// Empirical CDFs on [0, x_max] (x_max <= 0: the largest value), with axes, ticks and a legend.
// Throws std::invalid_argument for bad sizes or a series with no values.
Image PlotCdf(const std::vector<CdfSeries>& series, const std::string& x_label, double x_max = 0, int width = 640,
              int height = 420, const std::string& font_path = "");

}  // namespace blocks::render
