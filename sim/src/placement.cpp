#include "blocks/sim/placement.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace blocks::sim {

std::vector<Vec3> StablePlacements(const WorldModel& model, const WorldState& state, const PlacementQuery& q) {
  if (!std::isfinite(q.near.x) || !std::isfinite(q.near.y) || !std::isfinite(q.near.z))
    throw std::invalid_argument("placement near a non-finite point");
  if (!(q.radius >= 0) || !(q.grid_step > 0) || q.radius / q.grid_step > 1e4)
    throw std::invalid_argument("placement radius " + std::to_string(q.radius) + " m, step " +
                                std::to_string(q.grid_step) + " m");
  const double s = model.block_side;
  const int n = static_cast<int>(state.blocks.size());
  auto others = [&](auto&& fn) {
    for (int k = 0; k < n; ++k)
      if (k != q.moving_block) fn(state.blocks[static_cast<size_t>(k)].position);
  };
  struct Candidate {
    Vec3 p;
    double d2;
    int stack;  // 0 table, 1 stack top
  };
  std::vector<Candidate> out;
  auto d2 = [&](const Vec3& p) { return (p.x - q.near.x) * (p.x - q.near.x) + (p.z - q.near.z) * (p.z - q.near.z); };
  // Table spots whose footprint is clear of every other block and lies on the table.
  const double lim = model.table_half_extent - s / 2;
  const int r = static_cast<int>(std::floor(q.radius / q.grid_step));
  for (int i = -r; i <= r; ++i)
    for (int j = -r; j <= r; ++j) {
      const Vec3 p{q.near.x + i * q.grid_step, s / 2, q.near.z + j * q.grid_step};
      if (std::abs(p.x) > lim || std::abs(p.z) > lim || d2(p) > q.radius * q.radius) continue;
      bool clear = true;
      others([&](const Vec3& b) {
        clear &= std::abs(b.x - p.x) >= s + q.clearance || std::abs(b.z - p.z) >= s + q.clearance;
      });
      if (clear) out.push_back({p, d2(p), 0});
    }
  // Stack tops: blocks with nothing resting on them (the moving block does not count).
  for (int k = 0; k < n; ++k) {
    if (k == q.moving_block) continue;
    const Vec3& a = state.blocks[static_cast<size_t>(k)].position;
    bool covered = false;
    others([&](const Vec3& b) {
      covered |= b.y > a.y + s / 2 && std::abs(b.x - a.x) < s && std::abs(b.z - a.z) < s;
    });
    if (!covered) {
      const Vec3 p{a.x, a.y + s, a.z};
      out.push_back({p, d2(p), 1});
    }
  }
  std::sort(out.begin(), out.end(), [](const Candidate& a, const Candidate& b) {
    if (a.d2 != b.d2) return a.d2 < b.d2;
    if (a.stack != b.stack) return a.stack < b.stack;
    if (a.p.x != b.p.x) return a.p.x < b.p.x;
    return a.p.z < b.p.z;
  });
  std::vector<Vec3> points;
  points.reserve(out.size());
  for (const auto& c : out) points.push_back(c.p);
  return points;
}

}  // namespace blocks::sim
