// Planning a move: the network's prediction for each coordinate, then each piece of advice
// applied -- restrictive advice through the network's advice input (M4, M5) and, when following,
// learn::FollowRestrictiveAdvice / FollowByConditioning; corrective advice through the corrective
// grounding model -- giving the point the move will use. One core serves a single typed
// instruction and a whole split (batched).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "blocks/agent/advice.h"
#include "blocks/agent/models.h"
#include "blocks/learn/advice_model.h"
#include "blocks/learn/data.h"

namespace blocks::agent {

struct FollowSettings {
  bool enabled = true;           // the agent follows restrictive advice (--no-follow: the network alone)
  learn::FollowOptions options;  // style, margin, the from-centre ablation
};

// One piece of advice applied.
struct AdvisedStep {
  Advice advice;
  Eigen::Vector3d network = Eigen::Vector3d::Zero();  // m, the network's prediction with it (corrective: the point before)
  Eigen::Vector3d point = Eigen::Vector3d::Zero();    // m, after following or correcting
  bool followed = false;  // restrictive advice read by a grounding model and followed
  bool moved = false;     // following moved the network's prediction
  // Generated restrictive advice (a person's, an advisor's) whose region, as the grounding model
  // reads it, holds no point of the board: not followed, the network's point kept, as generated
  // advice the grounding model does not understand (ReadAdvice). Typed advice is refused instead.
  bool unfollowable = false;
};

// One line saying what an advice step was taken to be, for every command that prints it:
// `advice "TEXT": read as the lower left (ignored: wind, up); restrictive advice about the target,
// grounded as "In the lower left."; the network's prediction was moved to follow it`.
std::string DescribeAdviceStep(const AdvisedStep& s);

struct CoordinatePlan {
  learn::Quantity about = learn::Quantity::kTarget;
  learn::BaselinePredictor::Breakdown unadvised;  // the network alone
  std::vector<AdvisedStep> steps;                 // restrictive advice first (if any), then corrections
  const Eigen::Vector3d& point() const { return steps.empty() ? unadvised.prediction : steps.back().point; }
  // The network's own last prediction (before following), as the "network alone" rows report it.
  const Eigen::Vector3d& network() const { return steps.empty() ? unadvised.prediction : steps.back().network; }
  // Where a move grasps (the source): a block-choice network's likeliest block when no advice moved
  // it -- its mean readout, the reported prediction, can fall between two candidate blocks and
  // the executor would lift whichever is nearest --, else point().
  const Eigen::Vector3d& GraspPoint() const { return !steps.empty() || !unadvised.likeliest ? point() : *unadvised.likeliest; }
  const AdvisedStep* restrictive() const;  // the restrictive step, if any
  bool advised() const { return !steps.empty(); }
};

struct MovePlan {
  CoordinatePlan source, target;
  CoordinatePlan& of(learn::Quantity q) { return q == learn::Quantity::kSource ? source : target; }
  const CoordinatePlan& of(learn::Quantity q) const { return q == learn::Quantity::kSource ? source : target; }
};

// Plans `examples` given each one's advice (`advice[i]`, may be empty), the network's unadvised
// breakdowns already computed. Restrictive advice is one batched pass over all examples (advice
// where given), as for training and evaluation.
std::vector<CoordinatePlan> Replan(const CoordinateModel& model, const std::vector<const learn::Example*>& examples,
                                   const std::vector<CoordinateAdvice>& advice,
                                   const std::vector<learn::BaselinePredictor::Breakdown>& unadvised,
                                   const FollowSettings& follow);

// The network alone on `examples` (batched).
std::vector<learn::BaselinePredictor::Breakdown> PredictUnadvised(const CoordinateModel& model,
                                                                  const std::vector<const learn::Example*>& examples);

// One instruction on one board with its advice (typed: episode, interactive).
CoordinatePlan PlanOne(const CoordinateModel& model, const learn::World& world, const std::string& instruction,
                       const CoordinateAdvice& advice, const FollowSettings& follow);

// Whether a point lies in a region the advice names, on the table: a region's side that lies on
// the board's edge reaches the table's edge (the table is larger than the corpus's board).
bool InsideOnTable(const learn::Region& region, const Eigen::Vector3d& p);
bool InsideOnTable(const learn::RegionSet& region, const Eigen::Vector3d& p);

}  // namespace blocks::agent
