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
  int with_region = 0;          // advised examples whose advice named a region (corrective advice names none)
  int followed_moved = 0;       // advised predictions that following moved
  int unfollowable = 0;         // advised examples whose advice could not be followed (AdvisedStep::unfollowable)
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
// Scores plans already made (one per example of `split`, of `q`).
CoordinateEval ScoreCoordinate(learn::Quantity q, const learn::Split& split, std::vector<CoordinatePlan> plans);

// A model pair under a protocol: the one way every command runs one (`eval`, `table`, `simulate`,
// `task`, `simulate --whole-tasks`, `eval --predictions-out` and so `score`, Python), so that the
// same models, protocol, mode, following and seed give the same figures everywhere.
struct PairRun {
  Protocol protocol = Protocol::kNone;
  AdviceMode mode = AdviceMode::kWhenWrong;
  FollowSettings follow;
  // The run's seed. The one seeding rule: the person's sentences about the source are drawn from
  // seed 2s - 1 and about the target from 2s (PersonSeed; s = 1: 1 and 2), each person asked about
  // the run's examples in order; a whole task's move m of instruction set k is a run of its own
  // with seed 1 + 16 m + k (TaskMoveSeed). The self-generated protocols (M7-M9) draw nothing.
  uint64_t seed = 1;
};
uint64_t PersonSeed(uint64_t run_seed, learn::Quantity q);
uint64_t TaskMoveSeed(size_t move, int instruction_set);

struct PairPlans {
  std::vector<CoordinatePlan> source, target;  // per example
  int retried = 0;                             // M7: how often the person said "retry" (both coordinates)
  std::vector<CoordinatePlan>& of(learn::Quantity q) { return q == learn::Quantity::kSource ? source : target; }
  const std::vector<CoordinatePlan>& of(learn::Quantity q) const { return q == learn::Quantity::kSource ? source : target; }
};
// Throws std::invalid_argument when the models cannot serve the protocol (naming both).
PairPlans PlanPair(const ModelSet& models, const std::vector<const learn::Example*>& examples, const PairRun& run);

struct PairEval {
  CoordinateEval source, target;
  int retried = 0;
  int advised = 0;  // examples advised about either coordinate
  const CoordinateEval& of(learn::Quantity q) const { return q == learn::Quantity::kSource ? source : target; }
};
PairEval EvaluatePair(const ModelSet& models, const learn::Split& split, const PairRun& run);

// TrainConfig::dev_error for advice models: the test-time protocol (a person advises where the
// prediction is wrong, sentences seeded by `seed`; or M9's squares); the agent follows the advice
// when `follow` (restrictive advice with `margin`).
std::function<learn::ErrorSummary(const learn::BaselineModel&, const learn::Split&)> DevSelection(
    const learn::AdviceSetup& setup, Protocol protocol, uint64_t seed, bool follow, double margin);

}  // namespace blocks::agent
