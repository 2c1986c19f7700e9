// Area-averaging downscale (see renderer.h): separable, a horizontal pass then a vertical one,
// each output sample the coverage-weighted mean of the source samples under it.
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "blocks/render/renderer.h"

namespace blocks::render {

namespace {

struct Tap {
  int index;
  double weight;
};

// For each of `out` samples, the source samples of [0, in) it covers and their weights (summing
// to 1): output i covers [i * in / out, (i + 1) * in / out).
std::vector<std::vector<Tap>> Taps(int in, int out) {
  std::vector<std::vector<Tap>> taps(static_cast<size_t>(out));
  const double scale = static_cast<double>(in) / out;
  for (int i = 0; i < out; ++i) {
    const double lo = i * scale, hi = (i + 1) * scale;
    for (int s = static_cast<int>(std::floor(lo)); s < in && s < hi; ++s) {
      const double cover = std::min(hi, s + 1.0) - std::max(lo, static_cast<double>(s));
      if (cover > 0) taps[static_cast<size_t>(i)].push_back({s, cover / scale});
    }
  }
  return taps;
}

}  // namespace

Image Downscale(const Image& image, int width) {
  if (width < 1) throw std::invalid_argument("Downscale: width " + std::to_string(width) + " is not positive");
  if (image.width < 1 || image.height < 1 || image.rgba.size() != static_cast<size_t>(image.width) * image.height * 4)
    throw std::invalid_argument("Downscale: the image's size is inconsistent");
  if (width >= image.width) return image;
  const int height = std::max(1, static_cast<int>(std::lround(static_cast<double>(image.height) * width / image.width)));
  const auto across = Taps(image.width, width), down = Taps(image.height, height);
  // Horizontal pass: every source row to `width` samples.
  std::vector<double> rows(static_cast<size_t>(image.height) * width * 4, 0.0);
  for (int y = 0; y < image.height; ++y) {
    const uint8_t* in = image.rgba.data() + static_cast<size_t>(y) * image.width * 4;
    double* out = rows.data() + static_cast<size_t>(y) * width * 4;
    for (int x = 0; x < width; ++x)
      for (const Tap& t : across[static_cast<size_t>(x)])
        for (int c = 0; c < 4; ++c) out[4 * x + c] += t.weight * in[4 * t.index + c];
  }
  Image small;
  small.width = width;
  small.height = height;
  small.rgba.resize(static_cast<size_t>(width) * height * 4);
  std::vector<double> acc(static_cast<size_t>(width) * 4);
  for (int y = 0; y < height; ++y) {
    std::fill(acc.begin(), acc.end(), 0.0);
    for (const Tap& t : down[static_cast<size_t>(y)]) {
      const double* in = rows.data() + static_cast<size_t>(t.index) * width * 4;
      for (size_t k = 0; k < acc.size(); ++k) acc[k] += t.weight * in[k];
    }
    uint8_t* out = small.rgba.data() + static_cast<size_t>(y) * width * 4;
    for (size_t k = 0; k < acc.size(); ++k) out[k] = static_cast<uint8_t>(std::clamp(std::lround(acc[k]), 0L, 255L));
  }
  return small;
}

}  // namespace blocks::render
