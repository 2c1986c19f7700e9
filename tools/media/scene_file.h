// The JSON scene format of scenes/README.md: blocks with positions and optional colours, and
// optional instructions with gold moves.
#pragma once

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "blocks/learn/data.h"

namespace blocks::tools {

struct SceneInstruction {
  std::string text;
  std::optional<std::array<double, 3>> source;  // m, gold source (optional)
  std::optional<std::array<double, 3>> target;  // m, gold target (optional)
};

struct SceneFile {
  std::string name;
  std::vector<std::array<double, 3>> blocks;                  // m
  std::vector<std::optional<std::array<float, 3>>> colours;   // per block, 0..1 (optional)
  std::vector<SceneInstruction> instructions;
};

// Throws std::runtime_error naming the file and the offending field or value (unknown fields,
// wrong types, non-finite numbers, more than 20 blocks, empty instruction text).
SceneFile LoadSceneFile(const std::filesystem::path& path);
SceneFile ParseSceneText(const std::string& text, const std::filesystem::path& path);  // `path` names it in errors
void SaveSceneFile(const std::filesystem::path& path, const SceneFile& scene);  // atomic

// A dataset example's board (and its instruction with the gold move).
SceneFile SceneFromExample(const learn::Example& ex);
learn::World WorldFromScene(const SceneFile& scene);

}  // namespace blocks::tools
