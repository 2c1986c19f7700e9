#include "blocks/sim/render_scene.h"

namespace blocks::sim {

void FillRenderScene(const WorldModel& model, const WorldState& state, int highlighted, render::Scene* scene) {
  scene->table_half_extent = model.table_half_extent;
  scene->block_side = model.block_side;
  scene->blocks.clear();
  for (size_t i = 0; i < state.blocks.size(); ++i) {
    const BlockPose& b = state.blocks[i];
    render::SceneBlock sb;
    sb.position = {b.position.x, b.position.y, b.position.z};
    sb.orientation = {b.orientation.w, b.orientation.x, b.orientation.y, b.orientation.z};
    sb.colour = render::PaletteColour(static_cast<int>(i));
    sb.highlighted = static_cast<int>(i) == highlighted;
    scene->blocks.push_back(sb);
  }
}

WorldState StateFromPositions(const std::vector<Vec3>& positions) {
  WorldState s;
  for (const Vec3& p : positions) s.blocks.push_back({p, Quat{}});
  return s;
}

}  // namespace blocks::sim
