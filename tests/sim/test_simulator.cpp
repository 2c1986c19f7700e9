// Physics: stacking, falling, covering, source choice, clamping, validation, determinism.
#include <gtest/gtest.h>

#include <cmath>

#include "blocks/sim/render_scene.h"
#include "blocks/sim/simulator.h"

namespace blocks::sim {
namespace {

constexpr double kS = 0.1524;  // m, block side
constexpr double kH = kS / 2;

Vec3 At(double x, int level, double z) { return {x, kH + level * kS, z}; }

TEST(Simulator, SettlingARecordedStackMovesNothing) {
  Simulator s(WorldModel{}, {At(0, 0, 0), At(0, 1, 0), At(0, 2, 0), At(0, 3, 0), At(0, 4, 0), At(0.5, 0, 0.5)});
  const WorldState before = s.State();
  EXPECT_TRUE(s.Settle());
  const WorldState after = s.State();
  for (size_t i = 0; i < before.blocks.size(); ++i)
    EXPECT_LT(Distance(before.blocks[i].position, after.blocks[i].position), 0.01 * kS) << "block " << i;
}

TEST(Simulator, BlockPlacedOnAFourHighTowerStaysThere) {
  Simulator s(WorldModel{}, {At(0, 0, 0), At(0, 1, 0), At(0, 2, 0), At(0, 3, 0), At(0.6, 0, -0.4)});
  s.Settle();
  const MoveResult r = s.ExecuteMove({At(0.6, 0, -0.4), At(0, 4, 0)});
  EXPECT_EQ(r.moved_block, 4);
  EXPECT_TRUE(r.settled);
  EXPECT_LT(Distance(r.rest_position, At(0, 4, 0)), 0.05 * kS);
  EXPECT_LT(r.max_other_displacement, 0.02 * kS);
  EXPECT_EQ(r.fallen, 0);
}

TEST(Simulator, BlockReleasedHalfOverTheEdgeOfAStackFallsOff) {
  Simulator s(WorldModel{}, {At(0, 0, 0), At(0, 1, 0), At(0.6, 0, 0.6)});
  s.Settle();
  // The centre 0.6 sides beyond the stack's centre: more than half the block overhangs.
  const MoveResult r = s.ExecuteMove({At(0.6, 0, 0.6), At(0.6 * kS, 2, 0)});
  EXPECT_GT(r.release_point.y, At(0, 2, 0).y - 0.01) << "released on top of the stack";
  EXPECT_LT(r.rest_position.y, At(0, 1, 0).y) << "it must fall below the stack's top";
}

TEST(Simulator, CoveredTargetGetsTheBlockOnTop) {
  Simulator s(WorldModel{}, {At(0.3, 0, 0.3), At(-0.5, 0, -0.5)});
  s.Settle();
  // The target names the table at the occupied spot; the block lands on the block there.
  const MoveResult r = s.ExecuteMove({At(-0.5, 0, -0.5), At(0.3, 0, 0.3)});
  EXPECT_NEAR(r.rest_position.y, At(0, 1, 0).y, 0.02 * kS);
  EXPECT_NEAR(r.rest_position.x, 0.3, 0.05 * kS);
  EXPECT_LT(r.max_other_displacement, 0.02 * kS);
}

TEST(Simulator, SourceBetweenTwoStacksTakesTheNearerStacksTop) {
  // Stack A (2 high) at x = -0.3, stack B (3 high) at x = +0.3; the point is nearer to A.
  Simulator s(WorldModel{}, {At(-0.3, 0, 0), At(0.3, 0, 0), At(-0.3, 1, 0), At(0.3, 1, 0), At(0.3, 2, 0)});
  EXPECT_EQ(s.ChooseSourceBlock({-0.05, 0.0, 0.0}), 2) << "top of the nearer stack, never a block under others";
  EXPECT_EQ(s.ChooseSourceBlock({0.05, 0.0, 0.0}), 4);
  EXPECT_EQ(s.ChooseSourceBlock({0.3, kH, 0.0}), 4) << "pointing at the bottom block still takes the top";
}

TEST(Simulator, OffTableTargetIsClampedAndFlagged) {
  WorldModel m;
  Simulator s(m, {At(0, 0, 0)});
  s.Settle();
  const MoveResult r = s.ExecuteMove({At(0, 0, 0), {3.0, kH, -0.2}});
  EXPECT_TRUE(r.target_clamped);
  EXPECT_NEAR(r.clamped_target.x, m.table_half_extent - kH, 1e-12);
  EXPECT_NEAR(r.rest_position.x, m.table_half_extent - kH, 0.05 * kS);
  EXPECT_NEAR(r.rest_position.y, kH, 0.02 * kS);
  const MoveResult ok = s.ExecuteMove({r.rest_position, {0.2, kH, 0.2}});
  EXPECT_FALSE(ok.target_clamped);
}

std::string ErrorOf(const std::vector<Vec3>& blocks) {
  try {
    Simulator s(WorldModel{}, blocks);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(Simulator, BadScenesAreRejectedNamingTheBlocks) {
  const std::string nan = ErrorOf({At(0, 0, 0), {std::nan(""), kH, 0}});
  EXPECT_NE(nan.find("block 1 has a non-finite coordinate"), std::string::npos) << nan;
  const std::string overlap = ErrorOf({At(0, 0, 0), At(0.5, 0, 0), At(0.55, 0, 0.05)});
  EXPECT_NE(overlap.find("blocks 1 (0.5"), std::string::npos) << overlap;
  EXPECT_NE(overlap.find("and 2 (0.55"), std::string::npos) << overlap;
  EXPECT_NE(ErrorOf({At(1.5, 0, 0)}).find("off the table"), std::string::npos);
  EXPECT_NE(ErrorOf({{0, -0.2, 0}}).find("below the table top"), std::string::npos);
  EXPECT_NE(ErrorOf({}).find("no blocks"), std::string::npos);
  Simulator s(WorldModel{}, {At(0, 0, 0)});
  EXPECT_THROW(s.ExecuteMove({At(0, 0, 0), {0, std::nan(""), 0}}), std::invalid_argument);
}

// Box2D-style determinism: a fixed scene and move, hashed against a committed value. A change to
// Bullet, the world model's defaults or the gripper path moves it; update it deliberately.
constexpr uint64_t kGoldenHash = 0x312429d5c2af5e7dULL;

TEST(Simulator, DeterministicFinalStateMatchesCommittedHash) {
  auto run = [] {
    Simulator s(WorldModel{}, {At(0, 0, 0), At(0, 1, 0), At(0.4, 0, 0.2), At(-0.5, 0, 0.5)});
    s.Settle();
    s.ExecuteMove({At(-0.5, 0, 0.5), At(0.1 * kS, 2, 0)});
    s.ExecuteMove({At(0.4, 0, 0.2), At(-0.3, 0, -0.3)});
    return HashState(s.State());
  };
  const uint64_t a = run();
  EXPECT_EQ(a, run()) << "same scene and moves must give bit-identical states";
  EXPECT_EQ(a, kGoldenHash) << std::hex << "hash 0x" << a;
}

}  // namespace
}  // namespace blocks::sim

namespace blocks::sim {
namespace {

// The render scene labels every stack of two or more with its height, on its top block only.
TEST(RenderScene, StacksAreLabelledWithTheirHeightOnTheirTopBlock) {
  const double s = WorldModel{}.block_side;
  const WorldState state = StateFromPositions({{0.3, s / 2, 0.3}, {0.3, 1.5 * s, 0.3}, {0.3, 2.5 * s, 0.3}, {-0.4, s / 2, 0.1}});
  render::Scene scene;
  FillRenderScene(WorldModel{}, state, -1, &scene);
  ASSERT_EQ(scene.labels.size(), 1u);
  EXPECT_EQ(scene.labels[0].text, "3");
  EXPECT_DOUBLE_EQ(scene.labels[0].position[1], 3 * s);
  EXPECT_DOUBLE_EQ(scene.labels[0].position[0], 0.3);
}

}  // namespace
}  // namespace blocks::sim
