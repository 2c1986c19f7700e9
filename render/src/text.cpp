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

const TextRenderer::Glyph& TextRenderer::GlyphAt(char32_t code_point, int pixel_size) {
  const auto key = std::make_pair(pixel_size, code_point);
  if (const auto it = glyphs_.find(key); it != glyphs_.end()) return it->second;
  auto face = static_cast<FT_Face>(face_);
  FT_Set_Pixel_Sizes(face, 0, static_cast<FT_UInt>(pixel_size));
  Glyph g;
  if (FT_Load_Char(face, code_point, FT_LOAD_RENDER) == 0) {
    const FT_GlyphSlot slot = face->glyph;
    const FT_Bitmap& bm = slot->bitmap;
    g.loaded = true;
    g.advance = static_cast<int>(slot->advance.x >> 6);
    g.left = slot->bitmap_left;
    g.top = slot->bitmap_top;
    g.width = static_cast<int>(bm.width);
    g.rows = static_cast<int>(bm.rows);
    g.coverage.resize(static_cast<size_t>(g.width) * static_cast<size_t>(g.rows));
    for (unsigned r = 0; r < bm.rows; ++r)
      for (unsigned c = 0; c < bm.width; ++c) g.coverage[r * bm.width + c] = bm.buffer[r * static_cast<unsigned>(bm.pitch) + c];
  }
  return glyphs_.emplace(key, std::move(g)).first->second;
}

int TextRenderer::Measure(const std::string& utf8, int line_height) {
  const int size = line_height * 3 / 4;
  int w = 0;
  for (char32_t cp : DecodeUtf8(utf8))
    if (const Glyph& g = GlyphAt(cp, size); g.loaded) w += g.advance;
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
  const int size = line_height * 3 / 4;
  auto face = static_cast<FT_Face>(face_);
  FT_Set_Pixel_Sizes(face, 0, static_cast<FT_UInt>(size));
  const int baseline = y + static_cast<int>(face->size->metrics.ascender >> 6);
  int pen = x;
  for (char32_t cp : DecodeUtf8(utf8)) {
    const Glyph& g = GlyphAt(cp, size);
    if (!g.loaded) continue;
    for (int r = 0; r < g.rows; ++r) {
      for (int c = 0; c < g.width; ++c) {
        const int px = pen + g.left + c;
        const int py = baseline - g.top + r;
        if (px < 0 || py < 0 || px >= width || py >= height) continue;
        const float a = g.coverage[static_cast<size_t>(r) * static_cast<size_t>(g.width) + static_cast<size_t>(c)] / 255.0f;
        uint8_t* p = rgba->data() + (static_cast<size_t>(py) * static_cast<size_t>(width) + static_cast<size_t>(px)) * 4;
        for (int k = 0; k < 3; ++k) p[k] = static_cast<uint8_t>(p[k] * (1 - a) + 30 * a + 0.5f);
      }
    }
    pen += g.advance;
    if (pen >= width) break;
  }
}

}  // namespace blocks::render
