// The renderer, read back pixel by pixel.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "blocks/render/renderer.h"
#include "temp_dir.h"

namespace blocks::render {
namespace test_renderer {

namespace fs = std::filesystem;

constexpr double kS = 0.1524;

// The top view maps x in [-e, e] to columns and z in [e, -e] to rows, e = 1.02 * table half extent.
std::pair<int, int> TopPixel(double x, double z, int w = 512, int h = 512) {
  const double e = 1.02;
  return {static_cast<int>((x + e) / (2 * e) * w), static_cast<int>((e - z) / (2 * e) * h)};
}

Scene OneBlock(double x, double z, Rgb colour) {
  Scene s;
  SceneBlock b;
  b.position = {x, kS / 2, z};
  b.colour = colour;
  s.blocks.push_back(b);
  return s;
}

class RendererTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ::unsetenv("DISPLAY");  // offscreen: no X server is ever needed
    renderer_ = new Renderer();
  }
  static void TearDownTestSuite() {
    delete renderer_;
    renderer_ = nullptr;
  }
  static Renderer* renderer_;
};
Renderer* RendererTest::renderer_ = nullptr;

TEST_F(RendererTest, BlockColourAppearsAtItsProjectedPixelWithNoDisplay) {
  ASSERT_EQ(std::getenv("DISPLAY"), nullptr);
  const Image img = renderer_->Render(OneBlock(0.5, -0.3, {1.0f, 0.0f, 0.0f}), RenderOptions{});
  ASSERT_EQ(img.width, 512);
  ASSERT_EQ(img.height, 512);
  const auto [px, py] = TopPixel(0.5, -0.3);
  const auto c = img.At(px, py);
  EXPECT_GT(c[0], 180) << "red top face expected at (" << px << "," << py << ")";
  EXPECT_LT(c[1], 40);
  EXPECT_LT(c[2], 40);
  // The mirrored spot (x and z negated) shows the table, not the block.
  const auto [qx, qy] = TopPixel(-0.5, 0.3);
  const auto t = img.At(qx, qy);
  EXPECT_GT(t[0], 200);
  EXPECT_GT(t[1], 200);
}

TEST_F(RendererTest, TopOfTheImageIsPositiveZAndRightIsPositiveX) {
  Scene s = OneBlock(0.0, 0.7, {0.0f, 0.0f, 1.0f});  // "top row"
  SceneBlock b;
  b.position = {0.7, kS / 2, 0.0};  // right
  b.colour = {0.0f, 1.0f, 0.0f};
  s.blocks.push_back(b);
  const Image img = renderer_->Render(s, RenderOptions{});
  const auto top = img.At(256, TopPixel(0, 0.7).second);
  EXPECT_GT(top[2], 180);
  EXPECT_LT(top[0], 40);
  const auto right = img.At(TopPixel(0.7, 0).first, 256);
  EXPECT_GT(right[1], 180);
  EXPECT_LT(right[0], 40);
}

TEST_F(RendererTest, AdviceRegionTintsExactlyItsRectangle) {
  Scene s = OneBlock(-0.5, -0.5, {0.9f, 0.9f, 0.1f});
  const Image plain = renderer_->Render(s, RenderOptions{});
  Region r;
  r.x_min = 0.0;
  r.x_max = 0.8;
  r.z_min = 0.0;
  r.z_max = 0.8;
  s.regions.push_back(r);
  const Image tinted = renderer_->Render(s, RenderOptions{});
  const auto [x0, y1] = TopPixel(r.x_min, r.z_min);
  const auto [x1, y0] = TopPixel(r.x_max, r.z_max);
  int inside_changed = 0, inside = 0, outside_changed = 0;
  for (int y = 0; y < 512; ++y)
    for (int x = 0; x < 512; ++x) {
      const auto a = plain.At(x, y), b = tinted.At(x, y);
      const bool changed = a != b;
      const bool strictly_in = x > x0 + 1 && x < x1 - 1 && y > y0 + 1 && y < y1 - 1;
      const bool near_edge = x >= x0 - 1 && x <= x1 + 1 && y >= y0 - 1 && y <= y1 + 1;
      if (strictly_in) {
        ++inside;
        inside_changed += changed && b[2] > a[2] - 1 && b[0] < a[0];  // bluer
      } else if (!near_edge) {
        outside_changed += changed;
      }
    }
  EXPECT_EQ(inside_changed, inside) << "every pixel inside the region is tinted blue";
  EXPECT_EQ(outside_changed, 0) << "no pixel outside the region changes";
}

// The region is painted on the table under the blocks: a block inside it keeps its palette colour
// (a translucent overlay drawn over the blocks used to turn a green block inside a blue region
// teal), in the top view and in the perspective view.
TEST_F(RendererTest, ABlockInsideAnAdviceRegionKeepsItsColour) {
  for (const View view : {View::kTop, View::kPerspective}) {
    RenderOptions o;
    o.view = view;
    Scene s = OneBlock(0.4, 0.4, {0.17f, 0.63f, 0.17f});
    const Image plain = renderer_->Render(s, o);
    Region r;
    r.x_min = 0.0;
    r.x_max = 0.8;
    r.z_min = 0.0;
    r.z_max = 0.8;
    s.regions.push_back(r);
    const Image tinted = renderer_->Render(s, o);
    // The block's faces: pixels whose 3x3 neighbourhood is the block's green (its silhouette's
    // rim, where the bottom edge meets the painted table, is left out).
    auto green = [&](int x, int y) {
      const auto a = plain.At(x, y);
      return a[1] > a[0] + 60 && a[1] > a[2] + 60;
    };
    int block_pixels = 0, block_changed = 0;
    for (int y = 1; y < 511; ++y)
      for (int x = 1; x < 511; ++x) {
        bool interior = true;
        for (int dy = -1; dy <= 1 && interior; ++dy)
          for (int dx = -1; dx <= 1 && interior; ++dx) interior = green(x + dx, y + dy);
        if (!interior) continue;
        ++block_pixels;
        block_changed += tinted.At(x, y) != plain.At(x, y);
      }
    EXPECT_GT(block_pixels, 200) << "view " << static_cast<int>(view);
    EXPECT_EQ(block_changed, 0) << "view " << static_cast<int>(view) << ": the block's pixels keep their colour";
    if (view == View::kTop) {
      const auto [cx, cy] = TopPixel(0.4, 0.4);
      EXPECT_EQ(tinted.At(cx, cy), plain.At(cx, cy)) << "centre pixel of the block";
      const auto [tx, ty] = TopPixel(0.7, 0.1);
      EXPECT_NE(tinted.At(tx, ty), plain.At(tx, ty)) << "the table inside the region is tinted";
    }
  }
}

TEST_F(RendererTest, LabelsAreDrawnOnAWhitePatchAtTheirPointInTheTopView) {
  Scene s = OneBlock(0.4, 0.4, {0.84f, 0.15f, 0.16f});
  const Image plain = renderer_->Render(s, RenderOptions{});
  s.labels.push_back({{0.4, kS, 0.4}, "2"});
  const Image labelled = renderer_->Render(s, RenderOptions{});
  const auto [cx, cy] = TopPixel(0.4, 0.4);
  int white = 0, dark = 0, changed_far = 0;
  for (int y = cy - 12; y <= cy + 12; ++y)
    for (int x = cx - 12; x <= cx + 12; ++x) {
      const auto c = labelled.At(x, y);
      white += c[0] == 255 && c[1] == 255 && c[2] == 255;
      dark += c[0] < 90 && c[1] < 90 && c[2] < 90;
    }
  for (int y = 0; y < 512; ++y)
    for (int x = 0; x < 512; ++x)
      if (std::abs(x - cx) > 20 || std::abs(y - cy) > 20) changed_far += labelled.At(x, y) != plain.At(x, y);
  EXPECT_GT(white, 40) << "the white patch";
  EXPECT_GT(dark, 5) << "the digit";
  EXPECT_EQ(changed_far, 0) << "nothing else changes";
}

std::string Bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Soft shadows: the table just beside a resting block is darker than the bare table (which keeps
// its exact colour away from blocks), and a block carried high casts a fainter shadow.
TEST_F(RendererTest, ABlockCastsASoftShadowThatFadesWithHeight) {
  const std::array<uint8_t, 4> table = {static_cast<uint8_t>(std::lround(255 * kTableColour[0])),
                                        static_cast<uint8_t>(std::lround(255 * kTableColour[1])),
                                        static_cast<uint8_t>(std::lround(255 * kTableColour[2])), 255};
  Scene s = OneBlock(0.3, 0.3, {0.9f, 0.9f, 0.1f});
  const Image resting = renderer_->Render(s, RenderOptions{});
  s.blocks[0].position[1] = kS / 2 + 0.4;  // carried 0.4 m above the table
  const Image carried = renderer_->Render(s, RenderOptions{});
  // A point a tenth of a side beyond the block's -x face (inside the shadow's fading ring), on a
  // row through the block's centre; and a far point.
  const auto [bx, by] = TopPixel(0.3 - kS * 0.6, 0.3);
  const auto [fx, fy] = TopPixel(-0.55, -0.45);
  EXPECT_EQ(resting.At(fx, fy), table) << "the bare table far from the block";
  const auto near = resting.At(bx, by), high = carried.At(bx, by);
  EXPECT_LT(int(near[0]) + 20, int(table[0])) << "no shadow beside the resting block at (" << bx << "," << by << ")";
  EXPECT_GT(int(high[0]), int(near[0]) + 5) << "the carried block's shadow is not fainter";
  EXPECT_LT(int(high[0]), int(table[0])) << "the carried block casts no shadow at all";
}

// The perspective view is framed on the board: its four corners are inside the image, and the
// board spans most of the image's width (the old camera left a quarter of the image empty).
TEST_F(RendererTest, ThePerspectiveViewIsFramedOnTheBoard) {
  RenderOptions o;
  o.view = View::kPerspective;
  const Image img = renderer_->Render(OneBlock(0, 0, {0.9f, 0.1f, 0.1f}), o);
  // The board outline is drawn in (0.45, 0.42, 0.38); find its extent.
  int x0 = img.width, x1 = -1, y0 = img.height, y1 = -1;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      const auto c = img.At(x, y);
      if (std::abs(c[0] - 115) < 12 && std::abs(c[1] - 107) < 12 && std::abs(c[2] - 97) < 12) {
        x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
      }
    }
  ASSERT_GE(x1, 0) << "no board outline in the perspective view";
  EXPECT_GT(x0, 0);
  EXPECT_LT(x1, img.width - 1);
  EXPECT_GT(y0, 0);
  EXPECT_LT(y1, img.height - 1);
  // Framed with a block's width around the board: its near edge spans about 80% of the width.
  EXPECT_GT(x1 - x0, img.width * 75 / 100) << "the board spans " << x1 - x0 << " of " << img.width << " px";
  EXPECT_GT(y1 - y0, img.height * 60 / 100) << "the board spans " << y1 - y0 << " of " << img.height << " rows";
  // At most a fifth of the rows above the board hold nothing but background.
  int empty_rows = 0;
  for (int y = 0; y < img.height; ++y) {
    bool empty = true;
    for (int x = 0; x < img.width && empty; ++x) empty = img.At(x, y) == std::array<uint8_t, 4>{255, 255, 255, 255};
    empty_rows += empty;
  }
  EXPECT_LT(empty_rows, img.height / 5) << empty_rows << " empty rows";
}

// The legend is drawn in the image: each entry's glyph in its colour on a row under the caption,
// and nothing of it without entries.
TEST_F(RendererTest, TheLegendDrawsEachMarkersGlyphInItsColourUnderTheCaption) {
  Scene s = OneBlock(0, 0, {0.5f, 0.5f, 0.5f});
  s.caption = {"caption"};
  const Image plain = renderer_->Render(s, RenderOptions{});
  s.legend.push_back({MarkerShape::kSquare, false, {0.85f, 0.1f, 0.1f}, "gold target"});
  s.legend.push_back({MarkerShape::kSquare, true, {0.1f, 0.3f, 1.0f}, "target advice region"});
  const Image with = renderer_->Render(s, RenderOptions{});
  EXPECT_EQ(with.height, plain.height + RenderOptions{}.caption_line_height) << "one legend row";
  int red = 0, blue = 0;
  for (int y = plain.height - 4; y < with.height; ++y)
    for (int x = 0; x < with.width; ++x) {
      const auto c = with.At(x, y);
      red += c[0] == 217 && c[1] == 26 && c[2] == 26;
      blue += c[0] == 26 && c[1] == 77 && c[2] == 255;
    }
  EXPECT_GT(red, 20) << "the gold-target square's outline";
  // Same glyph size: a filled square has 1.8 times its 2-px outline's pixels at 12 px.
  EXPECT_GT(blue, red * 3 / 2) << "the region swatch is filled";
  int plain_red = 0;
  for (int y = 512; y < plain.height; ++y)
    for (int x = 0; x < plain.width; ++x) plain_red += plain.At(x, y)[0] == 217 && plain.At(x, y)[1] == 26;
  EXPECT_EQ(plain_red, 0) << "a legend drawn without entries";
}

TEST_F(RendererTest, SameSceneGivesByteIdenticalPngsAndTextChunks) {
  const fs::path dir = blocks::testing::FreshTemp("blocks_render_", "test");
  fs::remove_all(dir);
  fs::create_directories(dir);
  Scene s = OneBlock(0.1, 0.2, PaletteColour(3));
  s.markers.push_back({MarkerShape::kCross, {0.3, 0.0, 0.3}, {0, 0, 0}, kS});
  s.markers.push_back({MarkerShape::kCircle, {-0.3, 0.0, 0.3}, {1, 0, 0}, kS});
  s.caption = {"Move the block to the upper left.", "advice: the target is in the lower left"};
  RenderOptions o;
  o.view = View::kPerspective;
  WritePng(dir / "a.png", renderer_->Render(s, o), {{"Instruction", s.caption[0]}});
  WritePng(dir / "b.png", renderer_->Render(s, o), {{"Instruction", s.caption[0]}});
  EXPECT_EQ(Bytes(dir / "a.png"), Bytes(dir / "b.png"));
  std::map<std::string, std::string> text;
  const Image back = ReadPng(dir / "a.png", &text);
  EXPECT_EQ(back.height, 512 + 2 * o.caption_line_height + 8) << "caption strip below the board";
  EXPECT_EQ(text["Instruction"], s.caption[0]);
  // The caption strip holds dark text pixels.
  int dark = 0;
  for (int y = 512; y < back.height; ++y)
    for (int x = 0; x < back.width; ++x) dark += back.At(x, y)[0] < 100;
  EXPECT_GT(dark, 100);
  fs::remove_all(dir);
}

TEST_F(RendererTest, BadInputGetsClearErrorsAndNoPartialFile) {
  const Scene s = OneBlock(0, 0, {1, 1, 1});
  RenderOptions o;
  o.width = 0;
  EXPECT_THROW(renderer_->Render(s, o), std::invalid_argument);
  o.width = 100000;
  EXPECT_THROW(renderer_->Render(s, o), std::invalid_argument);
  EXPECT_THROW(renderer_->Render(Scene{}, RenderOptions{}), std::invalid_argument);
  const Image img = renderer_->Render(s, RenderOptions{});
  try {
    WritePng("/nonexistent/dir/x.png", img);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/x.png"), std::string::npos);
  }
  const fs::path ro = blocks::testing::FreshTemp("blocks_render_", "readonly");
  fs::remove_all(ro);
  fs::create_directories(ro);
  fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec);
  if (::geteuid() != 0) {  // root ignores directory permissions
    EXPECT_THROW(WritePng(ro / "x.png", img), std::runtime_error);
  }
  fs::permissions(ro, fs::perms::owner_all);
  EXPECT_TRUE(fs::is_empty(ro)) << "no partial or temporary file left behind";
  fs::remove_all(ro);
}

TEST(SideBySide, PlacesImagesLeftToRight) {
  Image a{2, 1, std::vector<uint8_t>(8, 0)}, b{1, 2, std::vector<uint8_t>(8, 100)};
  const Image c = SideBySide({a, b}, 1);
  EXPECT_EQ(c.width, 4);
  EXPECT_EQ(c.height, 2);
  EXPECT_EQ(c.At(0, 0)[0], 0);
  EXPECT_EQ(c.At(2, 0)[0], 255) << "gap";
  EXPECT_EQ(c.At(3, 1)[0], 100);
}

}  // namespace test_renderer
}  // namespace blocks::render

TEST(ToRgb, DropsAlphaKeepingRowOrder) {
  blocks::render::Image im;
  im.width = 2;
  im.height = 2;
  im.rgba = {1, 2, 3, 255, 4, 5, 6, 128, 7, 8, 9, 0, 10, 11, 12, 255};
  std::vector<uint8_t> rgb(12, 0);
  blocks::render::ToRgb(im, rgb.data());
  EXPECT_EQ(rgb, (std::vector<uint8_t>{1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12}));
}

// Downscale against the plain definition: every output pixel the mean of the source square it
// covers, each source pixel weighted by the area of it inside (a double loop over all pixels).
TEST(Downscale, MatchesThePlainAreaAverage) {
  blocks::render::Image im;
  im.width = 37;
  im.height = 23;
  im.rgba.resize(37 * 23 * 4);
  uint32_t state = 12345;
  for (auto& v : im.rgba) {
    state = state * 1664525u + 1013904223u;
    v = static_cast<uint8_t>(state >> 24);
  }
  const blocks::render::Image small = blocks::render::Downscale(im, 10);
  ASSERT_EQ(small.width, 10);
  ASSERT_EQ(small.height, 6) << "23 * 10 / 37 = 6.2, rounded";
  const double sx = 37.0 / 10, sy = 23.0 / 6;
  int worst = 0;
  for (int oy = 0; oy < 6; ++oy)
    for (int ox = 0; ox < 10; ++ox)
      for (int c = 0; c < 4; ++c) {
        double sum = 0;
        for (int y = 0; y < 23; ++y)
          for (int x = 0; x < 37; ++x) {
            const double wx = std::max(0.0, std::min(x + 1.0, (ox + 1) * sx) - std::max(1.0 * x, ox * sx));
            const double wy = std::max(0.0, std::min(y + 1.0, (oy + 1) * sy) - std::max(1.0 * y, oy * sy));
            sum += wx * wy * im.At(x, y)[static_cast<size_t>(c)];
          }
        const long ref = std::lround(sum / (sx * sy));
        worst = std::max(worst, static_cast<int>(std::abs(ref - small.At(ox, oy)[static_cast<size_t>(c)])));
      }
  EXPECT_LE(worst, 1) << "only the last rounding may differ";
}

TEST(Downscale, AveragesWholeBlocksExactlyAndRefusesBadWidths) {
  blocks::render::Image im;
  im.width = 4;
  im.height = 2;
  // Left 2x2 block: 0, 10, 20, 30 (mean 15); right: all 200.
  im.rgba = {0, 0, 0, 255, 10, 10, 10, 255, 200, 200, 200, 255, 200, 200, 200, 255,
             20, 20, 20, 255, 30, 30, 30, 255, 200, 200, 200, 255, 200, 200, 200, 255};
  const blocks::render::Image small = blocks::render::Downscale(im, 2);
  ASSERT_EQ(small.width, 2);
  ASSERT_EQ(small.height, 1);
  EXPECT_EQ(small.At(0, 0)[0], 15);
  EXPECT_EQ(small.At(1, 0)[0], 200);
  EXPECT_EQ(small.At(1, 0)[3], 255);
  EXPECT_EQ(blocks::render::Downscale(im, 4).rgba, im.rgba) << "no upscaling";
  EXPECT_THROW(blocks::render::Downscale(im, 0), std::invalid_argument);
  blocks::render::Image broken = im;
  broken.rgba.pop_back();
  EXPECT_THROW(blocks::render::Downscale(broken, 2), std::invalid_argument);
}
