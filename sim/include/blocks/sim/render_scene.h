// Fills the renderer's plain scene description from the world (MuJoCo's mjv_updateScene):
// sim/ knows nothing of GL; render/ draws the result.
#pragma once

#include "blocks/render/scene.h"
#include "blocks/sim/types.h"

namespace blocks::sim {

// Table and blocks (palette colours by index; `highlighted` is the moved block, -1 for none).
// Overlays and caption are left as they are in `scene`.
void FillRenderScene(const WorldModel& model, const WorldState& state, int highlighted, render::Scene* scene);

// The same for positions only (axis-aligned blocks).
WorldState StateFromPositions(const std::vector<Vec3>& positions);

}  // namespace blocks::sim
