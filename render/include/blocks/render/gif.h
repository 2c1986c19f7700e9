// Animated GIF (giflib): the frames of a move, played once through and looped.
#pragma once

#include <filesystem>
#include <vector>

#include "blocks/render/renderer.h"

namespace blocks::render {

struct Animation {
  std::vector<Image> frames;    // all the same size
  std::vector<int> delays_cs;   // per frame, centiseconds (GIF's unit), 1..65535
};

// Writes `animation` as a looping GIF89a, atomically (a temporary file, then rename). One global
// palette of at most 256 colours: the most frequent colours of the frames, each further colour
// drawn as its nearest palette entry (the renderer's flat shading uses few colours, so blocks keep
// their exact colours). After the first frame only the rectangle that changed is stored, and a
// frame identical to the one before adds its delay to it. Throws std::invalid_argument for no
// frames, frames of different sizes or a delay outside 1..65535; std::runtime_error naming the
// path when it cannot be written.
void WriteGif(const std::filesystem::path& path, const Animation& animation);
// The same GIF's bytes, for a caller that writes them itself (through a folder it holds open).
std::vector<uint8_t> EncodeGif(const Animation& animation);

// Reads a GIF into full frames (each sub-image composited over the frame before, as a viewer
// shows it). Throws std::runtime_error naming the path for a missing or corrupt file.
Animation ReadGif(const std::filesystem::path& path);

}  // namespace blocks::render
