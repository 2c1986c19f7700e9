#include "blocks/agent/scene.h"

#include "blocks/sim/render_scene.h"

namespace blocks::agent {

namespace {

std::array<double, 3> Arr(const Eigen::Vector3d& p) { return {p.x(), p.y(), p.z()}; }

void AddRegion(const CoordinatePlan& plan, const render::Rgba& colour, render::Scene* scene) {
  const AdvisedStep* s = plan.restrictive();
  if (s == nullptr || s->advice.grounded == nullptr) return;
  for (const learn::Region& c : learn::RegionCells(*s->advice.grounded, 16)) {
    render::Region r;
    r.x_min = c.x_min;
    r.x_max = c.x_max;
    r.z_min = c.z_min;
    r.z_max = c.z_max;
    r.colour = colour;
    scene->regions.push_back(r);
  }
}

}  // namespace

render::Scene EpisodeScene(const sim::WorldModel& world_model, const sim::WorldState& state, const SceneMarks& marks,
                           const MovePlan* plan, const std::vector<std::string>& caption) {
  render::Scene sc;
  sim::FillRenderScene(world_model, state, marks.highlighted, &sc);
  sc.markers.push_back({render::MarkerShape::kCross, Arr(marks.source), {0.05f, 0.05f, 0.05f}, 0.12});
  sc.markers.push_back({render::MarkerShape::kCircle, Arr(marks.target), {0.05f, 0.05f, 0.05f}, 0.14});
  if (marks.gold_source) sc.markers.push_back({render::MarkerShape::kSquare, Arr(*marks.gold_source), {0.1f, 0.6f, 0.1f}, 0.17});
  if (marks.gold_target) sc.markers.push_back({render::MarkerShape::kSquare, Arr(*marks.gold_target), {0.85f, 0.1f, 0.1f}, 0.17});
  if (plan != nullptr) {
    AddRegion(plan->target, {0.1f, 0.3f, 1.0f, 0.35f}, &sc);
    AddRegion(plan->source, {0.1f, 0.7f, 0.3f, 0.35f}, &sc);
  }
  sc.caption = caption;
  return sc;
}

SceneMarks MarksOf(const MoveRecord& r) {
  SceneMarks m;
  m.source = r.source.prediction;
  m.target = r.target.prediction;
  if (r.gold) {
    m.gold_source = r.gold->source;
    m.gold_target = r.gold->target;
  }
  m.highlighted = r.physics.grasped_block;
  return m;
}

}  // namespace blocks::agent
