// Stable places to put a block down. Lowering a block half onto another leaves it on an edge,
// from which it tips off (the physics does exactly that); a careful executor puts it either on
// the table where its footprint touches no other block or squarely on top of a stack.
#pragma once

#include <vector>

#include "blocks/sim/types.h"

namespace blocks::sim {

struct PlacementQuery {
  int moving_block = -1;     // index in the state, or -1; it is lifted, so it blocks nothing
  Vec3 near;                 // m, the wanted target
  double radius = 0.5;       // m, table spots searched within this x-z distance of `near`
  double grid_step = 0.02;   // m, spacing of the table spots
  double clearance = 0.005;  // m, gap kept between footprints
};

// Candidates sorted by x-z distance to `near` (ties: table before stack, then x, then z): table
// spots (y = half a block) on a grid centred at `near`, and the top of every stack in the world
// (y = its top block's centre + one block side), whatever their distance. Throws
// std::invalid_argument for a non-finite point or a bad radius / step.
std::vector<Vec3> StablePlacements(const WorldModel& model, const WorldState& state, const PlacementQuery& query);

}  // namespace blocks::sim
