// Stable placements: clear table spots and stack tops, and that the physics keeps a block there.
#include <gtest/gtest.h>

#include <cmath>

#include "blocks/sim/placement.h"
#include "blocks/sim/simulator.h"

namespace blocks::sim {
namespace test_placement {

constexpr double kS = 0.1524;  // m, block side
constexpr double kH = kS / 2;

Vec3 At(double x, int level, double z) { return {x, kH + level * kS, z}; }
double Xz(const Vec3& a, const Vec3& b) { return std::hypot(a.x - b.x, a.z - b.z); }

TEST(Placement, AClearSpotIsItsOwnFirstCandidate) {
  Simulator s(WorldModel{}, {At(0, 0, 0), At(0.6, 0, 0.6)});
  PlacementQuery q;
  q.moving_block = 1;
  q.near = {-0.5, 0.3, 0.4};
  const auto c = StablePlacements(s.model(), s.State(), q);
  ASSERT_FALSE(c.empty());
  EXPECT_LT(Xz(c[0], q.near), 1e-12);
  EXPECT_DOUBLE_EQ(c[0].y, kH) << "on the table";
}

TEST(Placement, HalfOnABlockBecomesTheStackTopOrAClearSpotAndStaysThere) {
  const std::vector<Vec3> world = {At(0, 0, 0), At(0, 1, 0), At(0.6, 0, 0.6), At(-0.6, 0, -0.6)};
  Simulator s(WorldModel{}, world);
  s.Settle();
  PlacementQuery q;
  q.moving_block = 2;
  q.near = At(0.5 * kS, 0, 0.1 * kS);  // half over the two-block stack at the origin
  const auto c = StablePlacements(s.model(), s.State(), q);
  ASSERT_FALSE(c.empty());
  bool saw_top = false;
  for (const Vec3& p : c) {
    if (p.y > kH + 1e-9) {
      saw_top |= Xz(p, At(0, 0, 0)) < 1e-3 && std::abs(p.y - At(0, 2, 0).y) < 1e-3;
      continue;
    }
    for (int k : {0, 1, 3}) {
      const Vec3& b = world[static_cast<size_t>(k)];
      EXPECT_TRUE(std::abs(b.x - p.x) >= kS || std::abs(b.z - p.z) >= kS)
          << "table spot (" << p.x << ", " << p.z << ") overlaps block " << k;
    }
  }
  EXPECT_TRUE(saw_top) << "the stack's top is a candidate";
  for (size_t i = 1; i < c.size(); ++i) EXPECT_LE(Xz(c[i - 1], q.near), Xz(c[i], q.near) + 1e-12) << "sorted";
  // The nearest candidate holds in the physics, where the raw point does not.
  Simulator raw(WorldModel{}, world), placed(WorldModel{}, world);
  raw.Settle();
  placed.Settle();
  const MoveResult r0 = raw.ExecuteMove({At(0.6, 0, 0.6), q.near});
  const MoveResult r1 = placed.ExecuteMove({At(0.6, 0, 0.6), c[0]});
  EXPECT_GT(Xz(r0.rest_position, q.near), 0.3 * kS) << "lowered half onto the stack, the block tips off";
  EXPECT_LT(Distance(r1.rest_position, c[0]), 0.05 * kS);
  EXPECT_EQ(r1.fallen, 0);
}

TEST(Placement, BadQueriesAreRejected) {
  Simulator s(WorldModel{}, {At(0, 0, 0)});
  PlacementQuery q;
  q.near = {NAN, 0, 0};
  EXPECT_THROW(StablePlacements(s.model(), s.State(), q), std::invalid_argument);
  q.near = {0, 0, 0};
  q.grid_step = 0;
  EXPECT_THROW(StablePlacements(s.model(), s.State(), q), std::invalid_argument);
}

}  // namespace test_placement
}  // namespace blocks::sim
