// Plain-data conversions between learn/ and sim/ types: the two libraries never see each other;
// the agent layer is where they meet.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "blocks/learn/data.h"
#include "blocks/sim/types.h"

namespace blocks::agent {

inline sim::Vec3 ToSim(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

inline Eigen::Vector3d FromSim(const sim::Vec3& v) { return {v.x, v.y, v.z}; }

// The board of a simulated state (block centres; orientations are dropped).
inline learn::World WorldFromState(const sim::WorldState& s) {
  learn::World w;
  w.num_blocks = static_cast<int>(s.blocks.size());
  for (int k = 0; k < w.num_blocks; ++k) w.xyz.col(k) = FromSim(s.blocks[static_cast<size_t>(k)].position);
  return w;
}

inline std::vector<sim::Vec3> ToSimPositions(const learn::World& w) {
  std::vector<sim::Vec3> out;
  for (int k = 0; k < w.num_blocks; ++k) out.push_back(ToSim(w.xyz.col(k)));
  return out;
}

// A board given by its block centres (m), as a caller outside the corpus gives one. Throws
// std::invalid_argument naming the block and value for no blocks or more than learn::kMaxBlocks,
// a non-finite coordinate, or one outside the box the corpus's boards lie in (learn::kMaxAbsXZ,
// learn::kMinHeight..kMaxHeight).
learn::World WorldFromPoints(const std::vector<Eigen::Vector3d>& points);

}  // namespace blocks::agent
