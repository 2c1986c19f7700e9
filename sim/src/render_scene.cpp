#include "blocks/sim/render_scene.h"

#include <cmath>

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
  // Stack heights: the top block of every stack of two or more is labelled with the stack's
  // height in blocks (levels counted from the table, so a block resting on a fallen one reads
  // as what it is).
  scene->labels.clear();
  const double side = model.block_side;
  for (size_t i = 0; i < state.blocks.size(); ++i) {
    const Vec3& p = state.blocks[i].position;
    bool top = true;
    for (size_t j = 0; j < state.blocks.size() && top; ++j) {
      const Vec3& q = state.blocks[j].position;
      top = j == i || q.y <= p.y + side / 2 || std::abs(q.x - p.x) > side / 2 || std::abs(q.z - p.z) > side / 2;
    }
    const int level = static_cast<int>(std::lround(p.y / side - 0.5)) + 1;
    if (top && level >= 2) scene->labels.push_back({{p.x, p.y + side / 2, p.z}, std::to_string(level)});
  }
}

WorldState StateFromPositions(const std::vector<Vec3>& positions) {
  WorldState s;
  for (const Vec3& p : positions) s.blocks.push_back({p, Quat{}});
  return s;
}

}  // namespace blocks::sim
