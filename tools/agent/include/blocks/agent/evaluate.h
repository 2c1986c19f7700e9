// Evaluation of a protocol over a split, and the dev error advice models are chosen by during
// training: the same planning as every episode, without the physics.
#pragma once

#include <memory>
#include <vector>

#include "blocks/agent/models.h"
#include "blocks/agent/plan.h"
#include "blocks/agent/protocol.h"
#include "blocks/learn/metric.h"
#include "blocks/learn/train.h"

namespace blocks::agent {

// One coordinate over a split.
struct CoordinateEval {
  learn::ErrorSummary error;    // final points
  learn::ErrorSummary network;  // the networks' own last predictions (before following)
  learn::ErrorSummary without;  // the network alone, no advice
  int advised = 0;              // examples given advice
  int inside = 0;               // advised final points inside the region the advice named
  int inside_network = 0;       // the same for the network's predictions
  int followed_moved = 0;       // advised predictions that following moved
  std::vector<CoordinatePlan> plans;  // per example
  // Per example, in block lengths (what `error`, `network` and `without` summarise; the intervals'
  // and paired comparisons' input).
  std::vector<double> errors, network_errors, without_errors;
  double inside_rate() const { return advised > 0 ? static_cast<double>(inside) / advised : 0.0; }
  double inside_network_rate() const { return advised > 0 ? static_cast<double>(inside_network) / advised : 0.0; }
};

// The source of a protocol for one coordinate (null for kNone). `seed` fixes a person's choice
// of sentences. M7 and M8 need the coordinate's advisor or region classifier (QuadrantRanker::For
// throws std::invalid_argument when `model` has neither); M9 centres on the advisor's prediction
// when there is one.
// How a run with `protocol` follows its advice: following needs the grounding model of the advice's
// kind (M5 models have the restrictive one, M4 models none); `no_follow` turns it off.
FollowSettings FollowFor(Protocol protocol, const ModelSet& models, bool no_follow);

std::unique_ptr<AdviceSource> MakeAdviceSource(Protocol protocol, AdviceMode mode, uint64_t seed,
                                               const CoordinateModel& model);

// Plans and scores one coordinate of every example of `split`.
CoordinateEval EvaluateCoordinate(const CoordinateModel& model, const learn::Split& split, AdviceSource* source,
                                  const FollowSettings& follow);

// TrainConfig::dev_error for advice models: the test-time protocol (a person advises where the
// prediction is wrong, sentences seeded by `seed`; or M9's squares); the agent follows the advice
// when `follow` (restrictive advice with `margin`).
std::function<learn::ErrorSummary(const learn::BaselineModel&, const learn::Split&)> DevSelection(
    const learn::AdviceSetup& setup, Protocol protocol, uint64_t seed, bool follow, double margin);

}  // namespace blocks::agent
