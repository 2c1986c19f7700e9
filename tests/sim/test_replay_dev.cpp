// Gold moves of the dev split executed in physics: recorded scenes settle in place and every
// moved block comes to rest at its recorded target (regression bounds on placement error).
#include <gtest/gtest.h>

#include "data_dir.h"
#include "blocks/learn/data.h"
#include "blocks/sim/simulator.h"

namespace blocks {
namespace test_replay_dev {

sim::Vec3 ToSim(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

TEST(ReplayDev, GoldMovesLandOnTheirRecordedTargets) {
  const learn::Split dev = learn::LoadSplit(blocks::testing::DataDir(), "dev");
  double worst_settle = 0, worst_rest = 0, worst_other = 0;
  for (const auto& [begin, end] : dev.moves) {
    const learn::Example& ex = dev.examples[static_cast<size_t>(begin)];
    std::vector<sim::Vec3> blocks;
    for (int k = 0; k < ex.world.num_blocks; ++k) blocks.push_back(ToSim(ex.world.xyz.col(k)));
    sim::Simulator s(sim::WorldModel{}, blocks);
    ASSERT_TRUE(s.Settle()) << ex.task << " move " << ex.move;
    const auto settled = s.State();
    for (size_t i = 0; i < blocks.size(); ++i)
      worst_settle = std::max(worst_settle, sim::Distance(blocks[i], settled.blocks[i].position) / learn::kBlockSide);
    const sim::MoveResult r = s.ExecuteMove({ToSim(ex.source), ToSim(ex.target)});
    EXPECT_EQ(r.moved_block, ex.moved_block) << ex.task << " move " << ex.move;
    const double rest = sim::Distance(r.rest_position, ToSim(ex.target)) / learn::kBlockSide;
    worst_rest = std::max(worst_rest, rest);
    worst_other = std::max(worst_other, r.max_other_displacement / learn::kBlockSide);
    EXPECT_LE(rest, 0.25) << ex.task << " move " << ex.move;
  }
  // Committed bounds (block lengths); measured 2026-12-13 well inside them.
  EXPECT_LE(worst_settle, 0.01);
  EXPECT_LE(worst_rest, 0.05);
  EXPECT_LE(worst_other, 0.1);
  std::printf("worst settle %.4f, worst rest error %.4f, worst other displacement %.4f block lengths\n", worst_settle,
              worst_rest, worst_other);
}

}  // namespace test_replay_dev
}  // namespace blocks
