// One episode end to end: predict (with optional advice), execute in physics, render before and
// after. Shared by `blocks episode` and `blocks demo`.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "blocks/render/renderer.h"
#include "blocks/sim/simulator.h"
#include "blocks/sim/types.h"
#include "cli_util.h"

namespace blocks::tools {

struct EpisodeInput {
  learn::World world;
  std::string instruction;
  std::optional<Eigen::Vector3d> gold_source, gold_target;  // m
  std::string advice;  // "" = none
  bool follow = true;  // the advised prediction follows the advice (learn::FollowRestrictiveAdvice)
  std::string name;
};

struct EpisodeOutput {
  nlohmann::json record;  // what episode.json holds
};

// The render scene of a board with the predicted and gold points, the advice region the
// grounding model reads (if any) and a caption.
render::Scene EpisodeScene(const sim::WorldModel& world_model, const sim::WorldState& state, int highlighted,
                           const Eigen::Vector3d& source, const Eigen::Vector3d& target,
                           const std::optional<Eigen::Vector3d>& gold_source,
                           const std::optional<Eigen::Vector3d>& gold_target, const learn::GroundingModel* grounding,
                           const std::string& advice, const std::vector<std::string>& caption);

// [x, y, z] for JSON records.
inline nlohmann::json JsonPoint(const Eigen::Vector3d& p) { return nlohmann::json::array({p.x(), p.y(), p.z()}); }

// One prediction of `predictor`'s quantity with an advice sentence added; with `follow` (a
// restrictive grounding model) the network's prediction then follows the advice.
struct AdvisedPrediction {
  Eigen::Vector3d network = Eigen::Vector3d::Zero();  // m, the network's advised prediction
  Eigen::Vector3d point = Eigen::Vector3d::Zero();    // m, after following (= network without)
  bool moved = false;                                 // following moved it into the region
};
AdvisedPrediction PredictWithAdvice(const learn::BaselinePredictor& predictor, const learn::AdviceSetup& setup,
                                    const learn::World& world, const std::string& instruction,
                                    const std::string& advice, const learn::GroundingModel* follow);

// Following advice about the target, the block goes down at the stable placement (clear table or
// a stack's top, sim::StablePlacements) nearest `target` that the advice's region holds whole
// (learn::CheckInsideWithMargin, learn::kBlockInsideMargin): lowered half onto another block, it would tip off,
// possibly out of the region. nullopt when no such placement exists.
std::optional<Eigen::Vector3d> StablePlacementInAdvice(const sim::Simulator& simulator, int moving_block,
                                                     const Eigen::Vector3d& target, const learn::GroundingModel& grounding,
                                                     const std::string& advice);

// Which model an advice sentence is about: the target unless it names the block/source and not
// the target.
bool AdviceIsAboutSource(const std::string& advice);

// Writes before.png, after.png and episode.png into `out_dir` (when a renderer is given) and
// returns the record. Throws std::invalid_argument for advice on a model without advice or advice
// the grounding model does not understand.
EpisodeOutput RunEpisode(const ModelPair& models, const AdviceContext& advice, const EpisodeInput& in,
                         render::Renderer* renderer, const render::RenderOptions& options,
                         const std::filesystem::path& out_dir);

}  // namespace blocks::tools
