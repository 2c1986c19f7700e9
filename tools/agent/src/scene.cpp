#include "blocks/agent/scene.h"

#include "blocks/sim/render_scene.h"

namespace blocks::agent {

namespace {

std::array<double, 3> Arr(const Eigen::Vector3d& p) { return {p.x(), p.y(), p.z()}; }

constexpr render::Rgb kMarkColour = {0.05f, 0.05f, 0.05f};
constexpr render::Rgb kGoldSourceColour = {0.1f, 0.6f, 0.1f};
constexpr render::Rgb kGoldTargetColour = {0.85f, 0.1f, 0.1f};
constexpr render::Rgb kGraspedColour = {1.0f, 0.85f, 0.0f};  // the renderer's highlight outline
constexpr render::Rgba kTargetRegionColour = {0.1f, 0.3f, 1.0f, 0.35f};
constexpr render::Rgba kSourceRegionColour = {0.1f, 0.7f, 0.3f, 0.35f};

// Returns whether the plan's restrictive advice had a region to draw.
bool AddRegion(const CoordinatePlan& plan, const render::Rgba& colour, render::Scene* scene) {
  const AdvisedStep* s = plan.restrictive();
  if (s == nullptr || s->advice.grounded == nullptr) return false;
  for (const learn::Region& c : learn::RegionCells(*s->advice.grounded, 16)) {
    render::Region r;
    r.x_min = c.x_min;
    r.x_max = c.x_max;
    r.z_min = c.z_min;
    r.z_max = c.z_max;
    r.colour = colour;
    scene->regions.push_back(r);
  }
  return true;
}

}  // namespace

render::Scene EpisodeScene(const sim::WorldModel& world_model, const sim::WorldState& state, const SceneMarks& marks,
                           const MovePlan* plan, const std::vector<std::string>& caption) {
  render::Scene sc;
  sim::FillRenderScene(world_model, state, marks.highlighted, &sc);
  using render::MarkerShape;
  if (marks.predicted) {
    sc.markers.push_back({MarkerShape::kCross, Arr(marks.source), kMarkColour, 0.12});
    sc.markers.push_back({MarkerShape::kCircle, Arr(marks.target), kMarkColour, 0.14});
    sc.legend.push_back({MarkerShape::kCross, false, kMarkColour, "predicted source"});
    sc.legend.push_back({MarkerShape::kCircle, false, kMarkColour, "predicted target"});
  }
  if (marks.gold_source) {
    sc.markers.push_back({MarkerShape::kSquare, Arr(*marks.gold_source), kGoldSourceColour, 0.17});
    sc.legend.push_back({MarkerShape::kSquare, false, kGoldSourceColour, "gold source"});
  }
  if (marks.gold_target) {
    sc.markers.push_back({MarkerShape::kSquare, Arr(*marks.gold_target), kGoldTargetColour, 0.17});
    sc.legend.push_back({MarkerShape::kSquare, false, kGoldTargetColour, "gold target"});
  }
  if (marks.highlighted >= 0) sc.legend.push_back({MarkerShape::kSquare, false, kGraspedColour, marks.highlight_label});
  if (plan != nullptr) {
    if (AddRegion(plan->target, kTargetRegionColour, &sc))
      sc.legend.push_back({MarkerShape::kSquare, true, render::OnTable(kTargetRegionColour), "target advice region"});
    if (AddRegion(plan->source, kSourceRegionColour, &sc))
      sc.legend.push_back({MarkerShape::kSquare, true, render::OnTable(kSourceRegionColour), "source advice region"});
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
