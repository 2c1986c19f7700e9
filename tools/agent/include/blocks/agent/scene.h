// The render scene of an episode (MuJoCo's mjv_updateScene): the board from sim/, the predicted
// and gold points, the grasped block, and the regions the advice names as the grounding model read
// them. Plain data: render/ draws it; this layer never renders.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "blocks/agent/episode.h"
#include "blocks/agent/plan.h"
#include "blocks/render/scene.h"
#include "blocks/sim/types.h"

namespace blocks::agent {

struct SceneMarks {
  Eigen::Vector3d source = Eigen::Vector3d::Zero(), target = Eigen::Vector3d::Zero();  // predicted, m
  std::optional<Eigen::Vector3d> gold_source, gold_target;                             // m
  int highlighted = -1;                                                                // the grasped block
  bool predicted = true;  // false before anything is predicted: no prediction marks, no legend for them
  std::string highlight_label = "grasped block";  // the legend's word for the highlighted block
};

// Restrictive advice of either coordinate is drawn as the cells its grounding model puts inside
// (target advice blue, source advice green).
render::Scene EpisodeScene(const sim::WorldModel& world_model, const sim::WorldState& state, const SceneMarks& marks,
                           const MovePlan* plan, const std::vector<std::string>& caption);

SceneMarks MarksOf(const MoveRecord& record);

}  // namespace blocks::agent
