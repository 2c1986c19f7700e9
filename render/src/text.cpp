#include "text.h"

#include <ft2build.h>
#include FT_FREETYPE_H

#include <stdexcept>

namespace blocks::render {

namespace {

// Decodes UTF-8; malformed bytes become U+FFFD rather than failing a caption.
std::vector<char32_t> DecodeUtf8(const std::string& s) {
  std::vector<char32_t> out;
  for (size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    int n = c < 0x80 ? 0 : (c >> 5) == 6 ? 1 : (c >> 4) == 14 ? 2 : (c >> 3) == 30 ? 3 : -1;
    if (n < 0 || i + static_cast<size_t>(n) >= s.size() + (n == 0 ? 1 : 0)) {
      out.push_back(0xFFFD);
      ++i;
      continue;
    }
    char32_t cp = n == 0 ? c : (c & (0x3F >> n));
    bool ok = true;
    for (int k = 1; k <= n; ++k) {
      const auto d = static_cast<unsigned char>(s[i + static_cast<size_t>(k)]);
      if ((d >> 6) != 2) ok = false;
      cp = (cp << 6) | (d & 0x3F);
    }
    out.push_back(ok ? cp : 0xFFFD);
    i += static_cast<size_t>(n) + 1;
  }
  return out;
}

}  // namespace

TextRenderer::TextRenderer(const std::string& font_path) {
  FT_Library lib = nullptr;
  if (FT_Init_FreeType(&lib) != 0) throw std::runtime_error("FreeType: cannot initialise");
  FT_Face face = nullptr;
  if (FT_New_Face(lib, font_path.c_str(), 0, &face) != 0) {
    FT_Done_FreeType(lib);
    throw std::runtime_error(font_path + ": cannot load the caption font (install fonts-dejavu-core)");
  }
  library_ = lib;
  face_ = face;
}

TextRenderer::~TextRenderer() {
  if (face_ != nullptr) FT_Done_Face(static_cast<FT_Face>(face_));
  if (library_ != nullptr) FT_Done_FreeType(static_cast<FT_Library>(library_));
}

int TextRenderer::Measure(const std::string& utf8, int line_height) {
  auto face = static_cast<FT_Face>(face_);
  FT_Set_Pixel_Sizes(face, 0, static_cast<FT_UInt>(line_height * 3 / 4));
  int w = 0;
  for (char32_t cp : DecodeUtf8(utf8))
    if (FT_Load_Char(face, cp, FT_LOAD_DEFAULT) == 0) w += static_cast<int>(face->glyph->advance.x >> 6);
  return w;
}

std::vector<std::string> TextRenderer::Wrap(const std::string& utf8, int line_height, int max_width) {
  std::vector<std::string> lines;
  std::string cur;
  size_t i = 0;
  while (i < utf8.size()) {
    const size_t j = utf8.find(' ', i);
    const std::string word = utf8.substr(i, j == std::string::npos ? std::string::npos : j - i);
    const std::string next = cur.empty() ? word : cur + " " + word;
    if (!cur.empty() && Measure(next, line_height) > max_width) {
      lines.push_back(cur);
      cur = word;
    } else {
      cur = next;
    }
    if (j == std::string::npos) break;
    i = j + 1;
  }
  if (!cur.empty() || lines.empty()) lines.push_back(cur);
  return lines;
}

void TextRenderer::Draw(const std::string& utf8, int x, int y, int line_height, std::vector<uint8_t>* rgba, int width,
                        int height) {
  auto face = static_cast<FT_Face>(face_);
  FT_Set_Pixel_Sizes(face, 0, static_cast<FT_UInt>(line_height * 3 / 4));
  const int baseline = y + static_cast<int>(face->size->metrics.ascender >> 6);
  int pen = x;
  for (char32_t cp : DecodeUtf8(utf8)) {
    if (FT_Load_Char(face, cp, FT_LOAD_RENDER) != 0) continue;
    const FT_GlyphSlot g = face->glyph;
    const FT_Bitmap& bm = g->bitmap;
    for (unsigned r = 0; r < bm.rows; ++r) {
      for (unsigned c = 0; c < bm.width; ++c) {
        const int px = pen + g->bitmap_left + static_cast<int>(c);
        const int py = baseline - g->bitmap_top + static_cast<int>(r);
        if (px < 0 || py < 0 || px >= width || py >= height) continue;
        const float a = bm.buffer[r * static_cast<unsigned>(bm.pitch) + c] / 255.0f;
        uint8_t* p = rgba->data() + (static_cast<size_t>(py) * static_cast<size_t>(width) + static_cast<size_t>(px)) * 4;
        for (int k = 0; k < 3; ++k) p[k] = static_cast<uint8_t>(p[k] * (1 - a) + 30 * a + 0.5f);
      }
    }
    pen += static_cast<int>(g->advance.x >> 6);
    if (pen >= width) break;
  }
}

}  // namespace blocks::render
