// Fuzz target: the scene-file parser, then the checks `episode` and `render` run on a scene.
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "media/scene_file.h"
#include "blocks/sim/simulator.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const blocks::tools::SceneFile sf = blocks::tools::ParseSceneText(text, "fuzz.json");
    std::vector<blocks::sim::Vec3> positions;
    for (const auto& b : sf.blocks) positions.push_back({b[0], b[1], b[2]});
    blocks::sim::ValidateBlocks(blocks::sim::WorldModel{}, positions);
    (void)blocks::tools::WorldFromScene(sf);
  } catch (const std::runtime_error&) {
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
