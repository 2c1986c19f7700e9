// Caption text through FreeType, composited on the CPU into an RGBA buffer.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace blocks::render {

class TextRenderer {
 public:
  explicit TextRenderer(const std::string& font_path);  // throws naming the font file
  ~TextRenderer();
  TextRenderer(const TextRenderer&) = delete;
  TextRenderer& operator=(const TextRenderer&) = delete;
  // Draws one UTF-8 line in dark grey with its top-left at (x, y); clipped to the buffer.
  // Width in px of a line at this line height.
  int Measure(const std::string& utf8, int line_height);
  // Splits a line at spaces so that each piece fits in `max_width` px (a single long word is
  // left whole and clipped).
  std::vector<std::string> Wrap(const std::string& utf8, int line_height, int max_width);
  void Draw(const std::string& utf8, int x, int y, int line_height, std::vector<uint8_t>* rgba, int width, int height);

 private:
  // A glyph as FreeType rendered it at one pixel size. Hinting a TrueType glyph runs its bytecode
  // (FreeType's TT_RunIns): without the cache it was 14% of `blocks serve`'s time under load.
  struct Glyph {
    bool loaded = false;  // false: the font cannot load it (skipped, as before)
    int advance = 0;      // px
    int left = 0, top = 0;
    int width = 0, rows = 0;
    std::vector<uint8_t> coverage;  // rows x width, 0..255
  };
  const Glyph& GlyphAt(char32_t code_point, int pixel_size);

  void* library_ = nullptr;  // FT_Library
  void* face_ = nullptr;     // FT_Face
  std::map<std::pair<int, char32_t>, Glyph> glyphs_;  // by (pixel size, code point)
};

}  // namespace blocks::render
