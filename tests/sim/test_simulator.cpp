// Physics: stacking, falling, covering, source choice, clamping, validation, determinism.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "blocks/sim/render_scene.h"
#include "blocks/sim/simulator.h"

namespace blocks::sim {
namespace test_simulator {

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

// A block put down across two stacks, or leaning from a tall stack onto a short
// one, was reported as "0 fallen" and nothing else. The move's result says which blocks are
// tilted (more than 10 degrees) or rest on two supports; a block flat on one stack is neither.
TEST(Simulator, ABlockAcrossTwoStacksOrTiltedIsReportedAfterTheMove) {
  {
    // Two blocks a hair apart (centres 0.16 m, gap 7.6 mm); the third put down between them.
    Simulator s(WorldModel{}, {At(-0.08, 0, 0), At(0.08, 0, 0), At(0.6, 0, 0.6)});
    s.Settle();
    const MoveResult r = s.ExecuteMove({At(0.6, 0, 0.6), At(0, 1, 0)});
    EXPECT_EQ(r.fallen, 0);
    EXPECT_EQ(r.on_two_supports, 1);
    EXPECT_EQ(r.unsteady_blocks, std::vector<int>{2});
    const auto rests = s.Rests();
    EXPECT_EQ(rests[2].supports, (std::vector<int>{0, 1}));
    EXPECT_EQ(rests[0].supports, std::vector<int>{-1}) << "the table";
    EXPECT_FALSE(rests[2].tilted()) << rests[2].tilt_deg;
  }
  {
    // Two blocks 0.3 m apart (a gap just under a block's side): put down off centre over the gap,
    // the block tips into it and comes to rest leaning across both, about 43 degrees, none fallen.
    Simulator s(WorldModel{}, {At(0, 0, 0), At(0.30, 0, 0), At(0.6, 0, 0.6)});
    s.Settle();
    const MoveResult r = s.ExecuteMove({At(0.6, 0, 0.6), At(0.12, 1, 0)});
    EXPECT_EQ(r.fallen, 0);
    EXPECT_EQ(r.tilted, 1);
    EXPECT_EQ(r.on_two_supports, 1);
    EXPECT_EQ(r.unsteady_blocks, std::vector<int>{2});
    const auto rests = s.Rests();
    EXPECT_GT(rests[2].tilt_deg, 30) << rests[2].tilt_deg;
    EXPECT_EQ(rests[2].supports, (std::vector<int>{0, 1}));
  }
  {
    Simulator s(WorldModel{}, {At(0, 0, 0), At(0.6, 0, 0.6)});
    s.Settle();
    const MoveResult r = s.ExecuteMove({At(0.6, 0, 0.6), At(0, 1, 0)});
    EXPECT_EQ(r.tilted, 0);
    EXPECT_EQ(r.on_two_supports, 0);
    EXPECT_TRUE(r.unsteady_blocks.empty());
    EXPECT_EQ(s.Rests()[1].supports, std::vector<int>{0});
  }
  EXPECT_NEAR(TiltDegrees(Quat{std::cos(M_PI / 8), std::sin(M_PI / 8), 0, 0}), 45.0, 1e-9);
  EXPECT_NEAR(TiltDegrees(Quat{std::cos(M_PI / 4), 0, 0, std::sin(M_PI / 4)}), 0.0, 1e-6) << "on another face: flat";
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

// An animation's frames come from the move's own steps: recording them does not change the
// physics (same final hash), the phases come in order, the first frame is the board at grasp and
// the last the settled board, and the frames are a frame interval apart in simulated time.
TEST(Simulator, RecordingAMoveKeepsItsPhysicsAndItsPhasesInOrder) {
  auto run = [](MoveRecording* rec) {
    Simulator s(WorldModel{}, {At(0, 0, 0), At(0, 1, 0), At(0.4, 0, 0.2), At(-0.5, 0, 0.5)});
    s.Settle();
    const WorldState start = s.State();
    s.ExecuteMove({At(-0.5, 0, 0.5), At(0.1 * kS, 2, 0)}, rec);
    if (rec != nullptr) {
      EXPECT_EQ(HashState(rec->frames.front().state), HashState(start));
      EXPECT_EQ(HashState(rec->frames.back().state), HashState(s.State()));
    }
    return HashState(s.State());
  };
  MoveRecording rec;
  rec.frame_interval = 1.0 / 20;
  EXPECT_EQ(run(&rec), run(nullptr));
  ASSERT_GE(rec.frames.size(), 10u);
  EXPECT_EQ(rec.frames.front().phase, MovePhase::kGrasp);
  EXPECT_EQ(rec.frames.back().phase, MovePhase::kSettle);
  std::vector<MovePhase> seen;
  for (size_t i = 0; i < rec.frames.size(); ++i) {
    const MovePhase p = rec.frames[i].phase;
    if (i > 0) {
      EXPECT_GE(static_cast<int>(p), static_cast<int>(rec.frames[i - 1].phase)) << "frame " << i;
    }
    if (seen.empty() || seen.back() != p) seen.push_back(p);
    if (i > 0 && i + 1 < rec.frames.size()) {
      EXPECT_NEAR(rec.frames[i].state.time - rec.frames[i - 1].state.time, rec.frame_interval, WorldModel{}.time_step)
          << "frame " << i;
    }
  }
  EXPECT_EQ(seen, (std::vector<MovePhase>{MovePhase::kGrasp, MovePhase::kLift, MovePhase::kCarry, MovePhase::kLower,
                                          MovePhase::kSettle}));
  // The held block rises during the lift and is above the tower's top when carried.
  double highest = 0;
  for (const auto& f : rec.frames) highest = std::max(highest, f.state.blocks[3].position.y);
  EXPECT_GT(highest, At(0, 2, 0).y);
  rec.frame_interval = 0;
  Simulator s(WorldModel{}, {At(0, 0, 0)});
  EXPECT_THROW(s.ExecuteMove({At(0, 0, 0), At(0.3, 0, 0)}, &rec), std::invalid_argument);
}

}  // namespace test_simulator
}  // namespace blocks::sim

namespace blocks::sim {
namespace test_simulator {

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

}  // namespace test_simulator
}  // namespace blocks::sim
