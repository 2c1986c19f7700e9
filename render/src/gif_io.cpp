#include <gif_lib.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <unordered_map>

#include "atomic_file.h"
#include "blocks/render/gif.h"

namespace blocks::render {

namespace fs = std::filesystem;

namespace {

uint32_t Rgb24(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) << 16 | static_cast<uint32_t>(p[1]) << 8 | static_cast<uint32_t>(p[2]);
}

int Distance2(uint32_t a, uint32_t b) {
  int d = 0;
  for (int shift = 0; shift <= 16; shift += 8) {
    const int c = static_cast<int>((a >> shift) & 0xFF) - static_cast<int>((b >> shift) & 0xFF);
    d += c * c;
  }
  return d;
}

// Median cut over (colour, count) pairs: the box with the widest channel range is split at its
// weighted median along that channel until there are `n` boxes; each box gives its weighted mean.
std::vector<uint32_t> MedianCut(std::vector<std::pair<uint32_t, uint64_t>> colours, size_t n) {
  struct Box {
    size_t begin, end;
  };
  auto channel = [](uint32_t c, int k) { return static_cast<int>((c >> (16 - 8 * k)) & 0xFF); };
  auto widest = [&](const Box& b, int* range) {
    int best = 0;
    *range = -1;
    for (int k = 0; k < 3; ++k) {
      int lo = 255, hi = 0;
      for (size_t i = b.begin; i < b.end; ++i) {
        lo = std::min(lo, channel(colours[i].first, k));
        hi = std::max(hi, channel(colours[i].first, k));
      }
      if (hi - lo > *range) {
        *range = hi - lo;
        best = k;
      }
    }
    return best;
  };
  std::vector<Box> boxes = {{0, colours.size()}};
  while (boxes.size() < n) {
    size_t pick = 0;
    int pick_range = 0, pick_channel = 0;
    for (size_t b = 0; b < boxes.size(); ++b) {
      int range = 0;
      const int k = widest(boxes[b], &range);
      if (range > pick_range) {
        pick = b;
        pick_range = range;
        pick_channel = k;
      }
    }
    if (pick_range == 0) break;  // every box holds one colour
    Box& b = boxes[pick];
    std::sort(colours.begin() + static_cast<std::ptrdiff_t>(b.begin), colours.begin() + static_cast<std::ptrdiff_t>(b.end),
              [&](const auto& x, const auto& y) { return channel(x.first, pick_channel) < channel(y.first, pick_channel); });
    uint64_t total = 0, acc = 0;
    for (size_t i = b.begin; i < b.end; ++i) total += colours[i].second;
    size_t mid = b.begin + 1;
    for (size_t i = b.begin; i + 1 < b.end; ++i) {
      acc += colours[i].second;
      mid = i + 1;
      if (2 * acc >= total) break;
    }
    const Box upper{mid, b.end};
    b.end = mid;
    boxes.push_back(upper);
  }
  std::vector<uint32_t> out;
  for (const Box& b : boxes) {
    double sum[3] = {0, 0, 0}, weight = 0;
    for (size_t i = b.begin; i < b.end; ++i) {
      for (int k = 0; k < 3; ++k) sum[k] += static_cast<double>(channel(colours[i].first, k)) * static_cast<double>(colours[i].second);
      weight += static_cast<double>(colours[i].second);
    }
    uint32_t c = 0;
    for (int k = 0; k < 3; ++k) c = c << 8 | static_cast<uint32_t>(std::lround(sum[k] / weight));
    out.push_back(c);
  }
  return out;
}

// The palette: with at most 256 colours, all of them; beyond, the 128 most frequent exactly (the
// flat-shaded faces, table and markers) and a median cut of the rest (text edges, blends).
std::vector<uint32_t> ChoosePalette(const std::unordered_map<uint32_t, uint64_t>& counts) {
  std::vector<std::pair<uint32_t, uint64_t>> colours(counts.begin(), counts.end());
  // Ties broken by colour: the palette does not depend on the hash map's order.
  std::sort(colours.begin(), colours.end(),
            [](const auto& a, const auto& b) { return a.second != b.second ? a.second > b.second : a.first < b.first; });
  std::vector<uint32_t> palette;
  const size_t exact = colours.size() <= 256 ? colours.size() : 128;
  for (size_t i = 0; i < exact; ++i) palette.push_back(colours[i].first);
  if (colours.size() > exact) {
    const auto rest = MedianCut({colours.begin() + static_cast<std::ptrdiff_t>(exact), colours.end()}, 256 - exact);
    palette.insert(palette.end(), rest.begin(), rest.end());
  }
  return palette;
}

// Maps colours to palette indices, remembering every colour it has seen.
class ColourIndex {
 public:
  explicit ColourIndex(const std::vector<uint32_t>& palette) : palette_(palette) {
    for (size_t i = 0; i < palette.size(); ++i) index_.emplace(palette[i], static_cast<uint8_t>(i));
  }
  uint8_t operator()(uint32_t c) {
    if (c == last_colour_) return last_index_;
    auto it = index_.find(c);
    if (it == index_.end()) {
      size_t best = 0;
      for (size_t i = 1; i < palette_.size(); ++i)
        if (Distance2(palette_[i], c) < Distance2(palette_[best], c)) best = i;
      it = index_.emplace(c, static_cast<uint8_t>(best)).first;
    }
    last_colour_ = c;
    last_index_ = it->second;
    return last_index_;
  }

 private:
  const std::vector<uint32_t>& palette_;
  std::unordered_map<uint32_t, uint8_t> index_;
  uint32_t last_colour_ = 0xFFFFFFFF;  // no 24-bit colour
  uint8_t last_index_ = 0;
};

struct Rect {
  int x = 0, y = 0, w = 0, h = 0;
};

// The smallest rectangle holding every pixel where a and b differ (w = 0: none).
Rect ChangedRect(const Image& a, const Image& b) {
  int x0 = a.width, y0 = a.height, x1 = -1, y1 = -1;
  const auto* pa = reinterpret_cast<const uint32_t*>(a.rgba.data());
  const auto* pb = reinterpret_cast<const uint32_t*>(b.rgba.data());
  for (int y = 0; y < a.height; ++y) {
    const size_t row = static_cast<size_t>(y) * static_cast<size_t>(a.width);
    if (std::equal(pa + row, pa + row + a.width, pb + row)) continue;
    y0 = std::min(y0, y);
    y1 = y;
    int l = 0, r = a.width - 1;
    while (pa[row + static_cast<size_t>(l)] == pb[row + static_cast<size_t>(l)]) ++l;
    while (pa[row + static_cast<size_t>(r)] == pb[row + static_cast<size_t>(r)]) --r;
    x0 = std::min(x0, l);
    x1 = std::max(x1, r);
  }
  if (y1 < 0) return {};
  return {x0, y0, x1 - x0 + 1, y1 - y0 + 1};
}

struct Encoded {
  Rect rect;
  int delay_cs = 0;
  std::vector<GifByteType> indices;  // rect.w * rect.h
};

struct GifWriter {
  GifFileType* gif = nullptr;
  ~GifWriter() {
    int err = 0;
    if (gif != nullptr) EGifCloseFile(gif, &err);
  }
};

int AppendBytes(GifFileType* gif, const GifByteType* data, int n) {
  auto* out = static_cast<std::vector<uint8_t>*>(gif->UserData);
  out->insert(out->end(), data, data + n);
  return n;
}

// giflib's message for an error code; GifErrorString returns null for codes it does not know.
std::string ErrorText(int code) {
  const char* s = GifErrorString(code);
  return s != nullptr ? s : "giflib error " + std::to_string(code);
}

void Check(int status, const std::string& path, const char* what) {
  if (status != GIF_OK) throw std::runtime_error(path + ": GIF encoding failed (" + what + ")");
}

// The GIF's bytes; `path` names the animation in messages.
std::vector<uint8_t> EncodeGifNamed(const std::string& path, const Animation& a) {
  if (a.frames.empty()) throw std::invalid_argument(path + ": an animation needs at least one frame");
  if (a.delays_cs.size() != a.frames.size())
    throw std::invalid_argument(path + ": " + std::to_string(a.frames.size()) + " frames but " +
                                std::to_string(a.delays_cs.size()) + " delays");
  const int w = a.frames[0].width, h = a.frames[0].height;
  for (size_t i = 0; i < a.frames.size(); ++i) {
    const Image& f = a.frames[i];
    if (f.width != w || f.height != h || w < 1 || h < 1 || w > 65535 || h > 65535 ||
        f.rgba.size() != static_cast<size_t>(w) * static_cast<size_t>(h) * 4)
      throw std::invalid_argument(path + ": frame " + std::to_string(i) + " is " + std::to_string(f.width) + "x" +
                                  std::to_string(f.height) + ", the first " + std::to_string(w) + "x" + std::to_string(h));
    if (a.delays_cs[i] < 1 || a.delays_cs[i] > 65535)
      throw std::invalid_argument(path + ": frame " + std::to_string(i) + " delay " + std::to_string(a.delays_cs[i]) +
                                  " cs outside 1..65535");
  }
  // What changed from frame to frame: only those pixels are counted, indexed and stored.
  std::vector<Rect> changed(a.frames.size());
  changed[0] = {0, 0, w, h};
  for (size_t i = 1; i < a.frames.size(); ++i) changed[i] = ChangedRect(a.frames[i - 1], a.frames[i]);
  std::unordered_map<uint32_t, uint64_t> counts;
  for (size_t i = 0; i < a.frames.size(); ++i) {
    const Rect& r = changed[i];
    for (int y = r.y; y < r.y + r.h; ++y) {
      const uint8_t* p = a.frames[i].rgba.data() + (static_cast<size_t>(y) * static_cast<size_t>(w) + static_cast<size_t>(r.x)) * 4;
      uint32_t run_colour = Rgb24(p);
      uint64_t run = 0;
      for (int x = 0; x < r.w; ++x, p += 4) {
        const uint32_t c = Rgb24(p);
        if (c != run_colour) {
          counts[run_colour] += run;
          run_colour = c;
          run = 0;
        }
        ++run;
      }
      counts[run_colour] += run;
    }
  }
  const std::vector<uint32_t> palette = ChoosePalette(counts);
  ColourIndex index(palette);
  std::vector<Encoded> out;
  for (size_t i = 0; i < a.frames.size(); ++i) {
    if (changed[i].w == 0) {  // nothing changed: the frame before is shown longer
      out.back().delay_cs = std::min(65535, out.back().delay_cs + a.delays_cs[i]);
      continue;
    }
    Encoded e;
    e.rect = changed[i];
    e.delay_cs = a.delays_cs[i];
    e.indices.resize(static_cast<size_t>(e.rect.w) * static_cast<size_t>(e.rect.h));
    size_t k = 0;
    for (int y = e.rect.y; y < e.rect.y + e.rect.h; ++y) {
      const uint8_t* p = a.frames[i].rgba.data() + (static_cast<size_t>(y) * static_cast<size_t>(w) + static_cast<size_t>(e.rect.x)) * 4;
      for (int x = 0; x < e.rect.w; ++x, p += 4) e.indices[k++] = index(Rgb24(p));
    }
    out.push_back(std::move(e));
  }

  std::vector<uint8_t> bytes;
  {
    GifWriter gw;
    int err = 0;
    gw.gif = EGifOpen(&bytes, AppendBytes, &err);
    if (gw.gif == nullptr) throw std::runtime_error(path + ": " + ErrorText(err));
    EGifSetGifVersion(gw.gif, true);  // GIF89a: delays and looping
    ColorMapObject* map = GifMakeMapObject(256, nullptr);
    if (map == nullptr) throw std::runtime_error("giflib: out of memory");
    for (size_t i = 0; i < 256; ++i) {
      const uint32_t c = i < palette.size() ? palette[i] : 0;
      map->Colors[i] = {static_cast<GifByteType>(c >> 16), static_cast<GifByteType>((c >> 8) & 0xFF), static_cast<GifByteType>(c & 0xFF)};
    }
    const int screen = EGifPutScreenDesc(gw.gif, w, h, 8, 0, map);
    GifFreeMapObject(map);
    Check(screen, path, "screen");
    // NETSCAPE2.0 application extension: loop forever.
    static GifByteType kNetscape[] = {'N', 'E', 'T', 'S', 'C', 'A', 'P', 'E', '2', '.', '0'};
    static GifByteType kLoop[] = {1, 0, 0};
    Check(EGifPutExtensionLeader(gw.gif, APPLICATION_EXT_FUNC_CODE), path, "loop");
    Check(EGifPutExtensionBlock(gw.gif, sizeof kNetscape, kNetscape), path, "loop");
    Check(EGifPutExtensionBlock(gw.gif, sizeof kLoop, kLoop), path, "loop");
    Check(EGifPutExtensionTrailer(gw.gif), path, "loop");
    for (Encoded& e : out) {
      GraphicsControlBlock gcb{};
      gcb.DisposalMode = DISPOSE_DO_NOT;  // the next sub-image is drawn over this frame
      gcb.UserInputFlag = false;
      gcb.DelayTime = e.delay_cs;
      gcb.TransparentColor = NO_TRANSPARENT_COLOR;
      GifByteType ext[4];
      EGifGCBToExtension(&gcb, ext);
      Check(EGifPutExtension(gw.gif, GRAPHICS_EXT_FUNC_CODE, 4, ext), path, "delay");
      Check(EGifPutImageDesc(gw.gif, e.rect.x, e.rect.y, e.rect.w, e.rect.h, false, nullptr), path, "image");
      for (int y = 0; y < e.rect.h; ++y)
        Check(EGifPutLine(gw.gif, e.indices.data() + static_cast<size_t>(y) * static_cast<size_t>(e.rect.w), e.rect.w), path,
              "pixels");
    }
    const int closed = EGifCloseFile(gw.gif, &err);
    gw.gif = nullptr;
    if (closed != GIF_OK) throw std::runtime_error(path + ": GIF encoding failed (" + ErrorText(err) + ")");
  }
  return bytes;
}

}  // namespace

std::vector<uint8_t> EncodeGif(const Animation& animation) { return EncodeGifNamed("animation", animation); }

void WriteGif(const fs::path& path, const Animation& animation) {
  WriteFileAtomically(path, EncodeGifNamed(path.string(), animation));
}

Animation ReadGif(const fs::path& path) {
  int err = 0;
  GifFileType* gif = DGifOpenFileName(path.c_str(), &err);
  if (gif == nullptr) throw std::runtime_error(path.string() + ": cannot open as GIF (" + ErrorText(err) + ")");
  struct Closer {
    GifFileType* g;
    ~Closer() {
      int e = 0;
      DGifCloseFile(g, &e);
    }
  } closer{gif};
  if (DGifSlurp(gif) != GIF_OK) throw std::runtime_error(path.string() + ": corrupt GIF (" + ErrorText(gif->Error) + ")");
  Animation a;
  Image canvas;
  canvas.width = gif->SWidth;
  canvas.height = gif->SHeight;
  canvas.rgba.assign(static_cast<size_t>(canvas.width) * static_cast<size_t>(canvas.height) * 4, 255);
  for (int i = 0; i < gif->ImageCount; ++i) {
    const SavedImage& im = gif->SavedImages[i];
    const GifImageDesc& d = im.ImageDesc;
    const ColorMapObject* map = d.ColorMap != nullptr ? d.ColorMap : gif->SColorMap;
    if (map == nullptr || d.Left < 0 || d.Top < 0 || d.Left + d.Width > canvas.width || d.Top + d.Height > canvas.height)
      throw std::runtime_error(path.string() + ": frame " + std::to_string(i) + " has no palette or lies outside the screen");
    GraphicsControlBlock gcb{};
    gcb.TransparentColor = NO_TRANSPARENT_COLOR;
    DGifSavedExtensionToGCB(gif, i, &gcb);
    for (int y = 0; y < d.Height; ++y)
      for (int x = 0; x < d.Width; ++x) {
        const int c = im.RasterBits[static_cast<size_t>(y) * static_cast<size_t>(d.Width) + static_cast<size_t>(x)];
        if (c == gcb.TransparentColor || c >= map->ColorCount) continue;
        uint8_t* p = canvas.rgba.data() +
                     (static_cast<size_t>(d.Top + y) * static_cast<size_t>(canvas.width) + static_cast<size_t>(d.Left + x)) * 4;
        p[0] = map->Colors[c].Red;
        p[1] = map->Colors[c].Green;
        p[2] = map->Colors[c].Blue;
        p[3] = 255;
      }
    a.frames.push_back(canvas);
    a.delays_cs.push_back(gcb.DelayTime);
  }
  return a;
}

}  // namespace blocks::render
