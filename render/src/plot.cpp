#include "blocks/render/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "text.h"

namespace blocks::render {

namespace {

struct Canvas {
  Image img;
  void Put(int x, int y, const Rgb& c) {
    if (x < 0 || y < 0 || x >= img.width || y >= img.height) return;
    uint8_t* p = img.rgba.data() + (static_cast<size_t>(y) * img.width + x) * 4;
    for (int k = 0; k < 3; ++k) p[k] = static_cast<uint8_t>(std::lround(255 * c[static_cast<size_t>(k)]));
  }
  // Bresenham, `thick` px square pen.
  void Line(int x0, int y0, int x1, int y1, const Rgb& c, int thick = 1) {
    const int dx = std::abs(x1 - x0), dy = -std::abs(y1 - y0), sx = x0 < x1 ? 1 : -1, sy = y0 < y1 ? 1 : -1;
    int err = dx + dy;
    for (;;) {
      for (int a = 0; a < thick; ++a)
        for (int b = 0; b < thick; ++b) Put(x0 + a - thick / 2, y0 + b - thick / 2, c);
      if (x0 == x1 && y0 == y1) break;
      const int e2 = 2 * err;
      if (e2 >= dy) {
        err += dy;
        x0 += sx;
      }
      if (e2 <= dx) {
        err += dx;
        y0 += sy;
      }
    }
  }
};

}  // namespace

Image PlotCdf(const std::vector<CdfSeries>& series, const std::string& x_label, double x_max, int width, int height,
              const std::string& font_path) {
  if (width < 200 || height < 150 || width > kMaxImageSide || height > kMaxImageSide)
    throw std::invalid_argument("plot size " + std::to_string(width) + "x" + std::to_string(height) + " out of range");
  if (series.empty()) throw std::invalid_argument("no series to plot");
  for (const auto& s : series)
    if (s.values.empty()) throw std::invalid_argument("series '" + s.label + "' has no values");
  if (x_max <= 0)
    for (const auto& s : series) x_max = std::max(x_max, *std::max_element(s.values.begin(), s.values.end()));
  if (!(x_max > 0)) x_max = 1;
  TextRenderer text(font_path.empty() ? std::string(BLOCKS_DEFAULT_FONT) : font_path);
  Canvas cv;
  cv.img.width = width;
  cv.img.height = height;
  cv.img.rgba.assign(static_cast<size_t>(width) * height * 4, 255);
  const int left = 56, right = width - 16, top = 16, bottom = height - 48;
  auto px = [&](double x) { return left + static_cast<int>(std::lround((right - left) * std::min(x, x_max) / x_max)); };
  auto py = [&](double f) { return bottom - static_cast<int>(std::lround((bottom - top) * f)); };
  const Rgb grid{0.88f, 0.88f, 0.88f}, axis{0.2f, 0.2f, 0.2f};
  const int lh = 16;
  for (int i = 0; i <= 10; ++i) {
    const double f = i / 10.0, x = x_max * i / 10.0;
    cv.Line(left, py(f), right, py(f), grid);
    cv.Line(px(x), top, px(x), bottom, grid);
    char buf[32];
    if (i % 2 == 0) {
      std::snprintf(buf, sizeof buf, "%.1f", f);
      text.Draw(buf, 18, py(f) - lh / 2, lh, &cv.img.rgba, width, height);
      std::snprintf(buf, sizeof buf, "%.3g", x);
      text.Draw(buf, px(x) - 8, bottom + 4, lh, &cv.img.rgba, width, height);
    }
  }
  cv.Line(left, bottom, right, bottom, axis);
  cv.Line(left, top, left, bottom, axis);
  text.Draw(x_label, left + (right - left) / 2 - text.Measure(x_label, lh) / 2, bottom + 22, lh, &cv.img.rgba, width, height);
  // Legend bottom right: CDF curves live in the upper left half.
  int legend_y = bottom - 8 - static_cast<int>(series.size()) * (lh + 2);
  for (const auto& s : series) {
    std::vector<double> v = s.values;
    std::sort(v.begin(), v.end());
    int x0 = px(0), y0 = py(0);
    for (size_t i = 0; i < v.size(); ++i) {
      const double f = static_cast<double>(i + 1) / v.size();
      const int x = px(v[i]);
      cv.Line(x0, y0, x, y0, s.colour, 2);  // step up at each value
      cv.Line(x, y0, x, py(f), s.colour, 2);
      x0 = x;
      y0 = py(f);
    }
    cv.Line(x0, y0, right, y0, s.colour, 2);
    cv.Line(right - 190, legend_y + 8, right - 170, legend_y + 8, s.colour, 3);
    text.Draw(s.label, right - 164, legend_y, lh, &cv.img.rgba, width, height);
    legend_y += lh + 2;
  }
  return cv.img;
}

}  // namespace blocks::render
