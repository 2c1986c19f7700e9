// The hand-written scenes in scenes/: valid files, and every gold move in them executes in physics
// and lands on its target (a regression bound on physical placement error).
#include <gtest/gtest.h>

#include <fstream>

#include "blocks/agent/convert.h"
#include "media/scene_file.h"
#include "blocks/sim/simulator.h"
#include "temp_dir.h"

namespace blocks::tools {
namespace test_scenes {
using agent::ToSimPositions;

namespace fs = std::filesystem;

TEST(Scenes, HandWrittenScenesLoadAndTheirGoldMovesLand) {
  int scenes = 0, moves = 0;
  for (const auto& e : fs::directory_iterator(fs::path(BLOCKS_SOURCE_DIR) / "scenes")) {
    if (e.path().extension() != ".json") continue;
    ++scenes;
    const SceneFile sf = LoadSceneFile(e.path());
    sim::Simulator s(sim::WorldModel{}, ToSimPositions(WorldFromScene(sf)));
    ASSERT_TRUE(s.Settle()) << e.path();
    for (const auto& ins : sf.instructions) {
      ASSERT_TRUE(ins.source && ins.target) << e.path() << ": " << ins.text;
      const sim::Vec3 src{(*ins.source)[0], (*ins.source)[1], (*ins.source)[2]};
      const sim::Vec3 tgt{(*ins.target)[0], (*ins.target)[1], (*ins.target)[2]};
      const sim::MoveResult r = s.ExecuteMove({src, tgt});
      EXPECT_LT(sim::Distance(r.grasp_point, src) / learn::kBlockSide, 0.05) << e.path() << ": " << ins.text;
      EXPECT_LT(sim::Distance(r.rest_position, tgt) / learn::kBlockSide, 0.25) << e.path() << ": " << ins.text;
      EXPECT_EQ(r.fallen, 0) << e.path() << ": " << ins.text;
      ++moves;
    }
  }
  EXPECT_GE(scenes, 3);
  EXPECT_GE(moves, 6);
}

TEST(Scenes, UnknownFieldsAndBadValuesAreNamed) {
  const fs::path f = blocks::testing::FreshTemp("blocks_scene_", "bad.json");
  auto error_of = [&](const std::string& text) {
    std::ofstream(f) << text;
    try {
      LoadSceneFile(f);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error_of(R"({"format": "blocks-scene-1", "blocks": [{"position": [0, 0.0762, 0]}], "colour": 1})")
                .find("unknown field 'colour'"),
            std::string::npos);
  EXPECT_NE(error_of(R"({"format": "blocks-scene-1", "blocks": [{"position": [0, "a", 0]}]})").find("blocks[0].position[1]"),
            std::string::npos);
  EXPECT_NE(error_of(R"({"format": "blocks-scene-1", "blocks": []})").find("non-empty"), std::string::npos);
  EXPECT_NE(error_of(R"({"format": "blocks-scene-1", "blocks": [{"position": [0, 0.0762, 0]}], "instructions": [{"text": " "}]})")
                .find("empty instruction"),
            std::string::npos);
  EXPECT_NE(error_of(R"({"blocks": [{"position": [0, 0.0762, 0]}]})").find("'format'"), std::string::npos);
  // Gold points off the table's box (1e308 made the error null, 5 m a 37.9 error).
  for (const char* target : {"[1e308, 0.0762, 0]", "[5, 0.0762, 0]", "[0, -0.5, 0]", "[0, 0.0762, -1.2]"}) {
    const std::string e = error_of(std::string(R"({"format": "blocks-scene-1", "blocks": [{"position": [0, 0.0762, 0]}], )") +
                                   R"("instructions": [{"text": "Move it.", "source": [0, 0.0762, 0], "target": )" + target + "}]}");
    EXPECT_NE(e.find("instructions[0].target ("), std::string::npos) << target << ": " << e;
    EXPECT_NE(e.find("outside the table's box"), std::string::npos) << e;
  }
  EXPECT_NE(error_of(R"({"format": "blocks-scene-1", "blocks": [{"position": [0, 0.0762, 0]}], "instructions": [{"text": "Move it.", "source": [2, 0.0762, 0]}]})")
                .find("instructions[0].source ("),
            std::string::npos);
  fs::remove(f);
}

}  // namespace test_scenes
}  // namespace blocks::tools
