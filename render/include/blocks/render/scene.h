// A plain description of what to draw: blocks, table, overlays and caption. No GL, no Bullet;
// sim/ fills the blocks, tools/ adds predictions and advice, render/ draws it.
// Units: metres; axes as in sim/ (x right, y up, z towards the top of the images).
#pragma once

#include <array>
#include <map>
#include <string>
#include <vector>

namespace blocks::render {

using Rgb = std::array<float, 3>;   // 0..1
using Rgba = std::array<float, 4>;  // 0..1

struct SceneBlock {
  std::array<double, 3> position{};               // m, cube centre
  std::array<double, 4> orientation{1, 0, 0, 0};  // unit quaternion w, x, y, z
  Rgb colour{0.8f, 0.8f, 0.8f};
  bool highlighted = false;  // the moved block: drawn with a bright outline
};

enum class MarkerShape { kCross, kCircle, kSquare };

struct Marker {
  MarkerShape shape = MarkerShape::kCross;
  std::array<double, 3> position{};  // m; drawn at this point's x-z (top view) or in 3-D
  Rgb colour{0, 0, 0};
  double size = 0.1524;  // m, edge length of the marker
};

struct Region {  // an axis-aligned rectangle on the table
  double x_min = 0, x_max = 0, z_min = 0, z_max = 0;  // m
  Rgba colour{0.1f, 0.3f, 1.0f, 0.35f};               // translucent blue
};

// A short text drawn in the top view at a point's pixel, on a white patch (the height of a stack,
// which a top view cannot show otherwise).
struct Label {
  std::array<double, 3> position{};  // m
  std::string text;
};

// One entry of the legend row under the caption: the marker's glyph (or, filled, a region's
// swatch) in its colour, then its meaning.
struct LegendEntry {
  MarkerShape shape = MarkerShape::kCross;
  bool filled = false;  // a filled square: an advice region's colour
  Rgb colour{0, 0, 0};
  std::string text;
};

struct Scene {
  double table_half_extent = 1.0;  // m
  double board_half_extent = 0.8;  // m, the corpus's board outline
  double block_side = 0.1524;      // m
  std::vector<SceneBlock> blocks;
  std::vector<Marker> markers;
  std::vector<Region> regions;
  std::vector<Label> labels;
  std::vector<std::string> caption;  // lines of the caption strip (UTF-8)
  std::vector<LegendEntry> legend;   // drawn as one row below the caption (wrapping if need be)
};

inline constexpr Rgb kTableColour = {0.93f, 0.91f, 0.86f};

// What a translucent region looks like painted on the bare table (for a legend swatch).
inline Rgb OnTable(const Rgba& c) {
  return {c[3] * c[0] + (1 - c[3]) * kTableColour[0], c[3] * c[1] + (1 - c[3]) * kTableColour[1],
          c[3] * c[2] + (1 - c[3]) * kTableColour[2]};
}

enum class View { kTop, kPerspective };

struct RenderOptions {
  int width = 512;   // px
  int height = 512;  // px, the board image; the caption strip is added below
  View view = View::kTop;
  int caption_line_height = 18;  // px
};

// Ten well-separated colours (Tableau 10), by block index; documented in docs/IMAGES.md.
inline Rgb PaletteColour(int index) {
  static constexpr std::array<Rgb, 10> kPalette = {{{0.12f, 0.47f, 0.71f},
                                                    {1.00f, 0.50f, 0.05f},
                                                    {0.17f, 0.63f, 0.17f},
                                                    {0.84f, 0.15f, 0.16f},
                                                    {0.58f, 0.40f, 0.74f},
                                                    {0.55f, 0.34f, 0.29f},
                                                    {0.89f, 0.47f, 0.76f},
                                                    {0.50f, 0.50f, 0.50f},
                                                    {0.74f, 0.74f, 0.13f},
                                                    {0.09f, 0.75f, 0.81f}}};
  const int n = static_cast<int>(kPalette.size());
  return kPalette[static_cast<size_t>(((index % n) + n) % n)];
}

}  // namespace blocks::render
