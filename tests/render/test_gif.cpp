// The GIF writer and reader: pixels come back exactly when the frames hold at most 256 colours,
// an unchanged frame lengthens the one before, frequent colours stay exact beyond 256, and bad
// animations and paths are refused by name.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <unistd.h>

#include "blocks/render/gif.h"
#include "temp_dir.h"

namespace blocks::render {
namespace test_gif {

namespace fs = std::filesystem;

Image Filled(int w, int h, std::array<uint8_t, 3> c) {
  Image im;
  im.width = w;
  im.height = h;
  im.rgba.resize(static_cast<size_t>(w) * h * 4);
  for (size_t i = 0; i < im.rgba.size(); i += 4) {
    im.rgba[i] = c[0];
    im.rgba[i + 1] = c[1];
    im.rgba[i + 2] = c[2];
    im.rgba[i + 3] = 255;
  }
  return im;
}

void Paint(Image* im, int x0, int y0, int w, int h, std::array<uint8_t, 3> c) {
  for (int y = y0; y < y0 + h; ++y)
    for (int x = x0; x < x0 + w; ++x)
      for (int k = 0; k < 3; ++k) im->rgba[(static_cast<size_t>(y) * im->width + x) * 4 + k] = c[static_cast<size_t>(k)];
}

fs::path Temp(const std::string& name) { return blocks::testing::FreshTemp("blocks_gif_", name); }

TEST(Gif, FramesRoundTripExactlyAndAnUnchangedFrameLengthensTheOneBefore) {
  Animation a;
  Image f = Filled(40, 30, {240, 235, 220});
  Paint(&f, 2, 2, 6, 6, {31, 119, 180});
  a.frames.push_back(f);
  Paint(&f, 2, 2, 6, 6, {240, 235, 220});
  Paint(&f, 20, 10, 6, 6, {31, 119, 180});  // the block moved
  a.frames.push_back(f);
  a.frames.push_back(f);                    // and stayed
  a.delays_cs = {50, 5, 7};
  const fs::path p = Temp("roundtrip.gif");
  WriteGif(p, a);
  const Animation b = ReadGif(p);
  ASSERT_EQ(b.frames.size(), 2u);
  EXPECT_EQ(b.delays_cs, (std::vector<int>{50, 12}));
  EXPECT_EQ(b.frames[0].rgba, a.frames[0].rgba);
  EXPECT_EQ(b.frames[1].rgba, a.frames[2].rgba);
  EXPECT_FALSE(fs::exists(p.string() + ".tmp." + std::to_string(::getpid())));
  fs::remove(p);
}

TEST(Gif, BeyondTwoHundredAndFiftySixColoursTheFrequentOnesStayExact) {
  Image f = Filled(128, 128, {214, 39, 40});  // a large red area
  for (int y = 0; y < 64; ++y)                 // and a 4,096-colour gradient
    for (int x = 0; x < 64; ++x) Paint(&f, x, y, 1, 1, {static_cast<uint8_t>(x * 4), static_cast<uint8_t>(y * 4), 128});
  const fs::path p = Temp("many.gif");
  WriteGif(p, {{f}, {10}});
  const Image g = ReadGif(p).frames.at(0);
  EXPECT_EQ(g.At(100, 100), f.At(100, 100));
  int worst = 0;
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x)
      for (int k = 0; k < 3; ++k) worst = std::max(worst, std::abs(int(g.At(x, y)[k]) - int(f.At(x, y)[k])));
  EXPECT_LE(worst, 40) << "a gradient pixel drawn far from its colour";
  fs::remove(p);
}

TEST(Gif, BadAnimationsAndPathsAreRefusedByName) {
  const Image f = Filled(8, 8, {0, 0, 0});
  EXPECT_THROW(WriteGif(Temp("none.gif"), {}), std::invalid_argument);
  EXPECT_THROW(WriteGif(Temp("sizes.gif"), {{f, Filled(9, 8, {0, 0, 0})}, {1, 1}}), std::invalid_argument);
  EXPECT_THROW(WriteGif(Temp("delay.gif"), {{f}, {0}}), std::invalid_argument);
  EXPECT_THROW(WriteGif(Temp("count.gif"), {{f}, {1, 2}}), std::invalid_argument);
  try {
    WriteGif("/nonexistent/dir/a.gif", {{f}, {1}});
    ADD_FAILURE() << "wrote into a missing directory";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/a.gif"), std::string::npos) << e.what();
  }
  const fs::path cut = Temp("cut.gif");
  WriteGif(cut, {{f, Filled(8, 8, {255, 0, 0})}, {1, 1}});
  fs::resize_file(cut, fs::file_size(cut) / 2);
  try {
    ReadGif(cut);
    ADD_FAILURE() << "read a truncated GIF";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(cut.string()), std::string::npos) << e.what();
  }
  fs::remove(cut);
}

}  // namespace test_gif
}  // namespace blocks::render
