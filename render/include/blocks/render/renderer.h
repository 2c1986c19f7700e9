// Offscreen OpenGL through OSMesa (Mesa's software rasteriser; no display, no GPU). One Renderer
// owns one GL context, reused for every image.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "blocks/render/scene.h"

namespace blocks::render {

struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> rgba;  // row-major, top row first, 4 bytes per pixel
  std::array<uint8_t, 4> At(int x, int y) const;
};

inline constexpr int kMaxImageSide = 8192;  // px
// Caption lines longer than this are cut ("..."); at most this many wrapped lines are drawn.
inline constexpr size_t kMaxCaptionLineChars = 400;
inline constexpr size_t kMaxCaptionLines = 12;

// An offscreen GL context (OSMesa) that draws scenes. One thread at a time may use a renderer; it
// may be a different thread each call (the context is current only during Render).
class Renderer {
 public:
  // Throws std::runtime_error if no OSMesa context can be made or the font cannot be loaded.
  explicit Renderer(const std::string& font_path = "");
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Throws std::invalid_argument for sizes outside 1..kMaxImageSide or a scene without blocks.
  Image Render(const Scene& scene, const RenderOptions& options);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Places images left to right on a white background (heights may differ).
Image SideBySide(const std::vector<Image>& images, int gap = 8);
// Places images top to bottom on a white background (widths may differ).
Image Stacked(const std::vector<Image>& images, int gap = 8);

// The image shrunk to `width` px (the height in proportion, rounded, at least 1) by area
// averaging: each output pixel is the mean of the source pixels it covers, weighted by the share
// of each it covers (a box filter; no ringing, thin lines fade rather than vanish). Thumbnails.
// A width at or above the image's returns a copy; throws std::invalid_argument for width < 1 or
// an inconsistent image.
Image Downscale(const Image& image, int width);

// Writes a PNG with tEXt chunks (key -> value), atomically: a temporary file in the same
// directory, then rename. Throws std::runtime_error naming the path when it cannot be written.
void WritePng(const std::filesystem::path& path, const Image& image,
              const std::map<std::string, std::string>& text = {});
// The same PNG's bytes, for a caller that writes them itself (through a folder it holds open).
// Throws std::invalid_argument for an inconsistent image.
std::vector<uint8_t> EncodePng(const Image& image, const std::map<std::string, std::string>& text = {});

// The image's RGB bytes, row-major, top row first, 3 per pixel, into `rgb` (width * height * 3
// bytes): how an image is handed to a caller that keeps no alpha (the Python package's arrays).
void ToRgb(const Image& image, uint8_t* rgb);

// Reads a PNG (RGBA8) and its text chunks (tests, validation, thumbnails). Throws
// std::runtime_error naming the file when it is not a PNG, is corrupt, or has a side above kMaxImageSide.
Image ReadPng(const std::filesystem::path& path, std::map<std::string, std::string>* text = nullptr);

}  // namespace blocks::render
