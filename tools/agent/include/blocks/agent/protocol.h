// Advice sources and the test-time protocols built on them. A source is asked, example by
// example, what advice it gives about one coordinate given what the agent predicts now; it may
// answer again after the agent has used its advice (retry). The planning loop asks until no
// source gives more.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "blocks/agent/advice.h"
#include "blocks/agent/plan.h"
#include "blocks/learn/tensor.h"

namespace blocks::agent {

// The test-time protocols (the paper's rows). Only those listed here exist.
enum class Protocol {
  kNone,         // no advice (M2)
  kRestrictive,  // M4, M5: a person names the gold quadrant where the prediction is in the wrong one
};
const char* ProtocolName(Protocol p);  // "none", "M5"
// "none", "M5"; "M4" is the same person (the model decides how advice enters). Throws
// std::invalid_argument naming the value and the choices.
Protocol ParseProtocol(const std::string& name);

// When the simulated person gives advice: where the unadvised prediction lies in the wrong
// quadrant (the paper's test protocol), or always.
enum class AdviceMode { kWhenWrong, kAlways };

struct AdviceQuery {
  const learn::Example& example;  // board, instruction and, for a simulated person, the gold move
  learn::Quantity about;
  const CoordinatePlan& plan;     // what the agent predicts now (the network alone in the first round)
  int round;                      // 0 first, 1 after the first advice was used, ...
};

class AdviceSource {
 public:
  virtual ~AdviceSource() = default;
  // The next advice about query.about, or nothing (none needed, or no more).
  virtual std::optional<AdviceText> Next(const AdviceQuery& query) = 0;
};

// A person who knows the gold move and names its quadrant in a held-out paraphrase
// (learn::SentenceSet::kTest; the sentence's choice drawn from Rng(MixSeed({seed, 0xAD}))), once,
// where the unadvised prediction's quadrant is wrong (or always).
class RestrictivePerson : public AdviceSource {
 public:
  RestrictivePerson(AdviceMode mode, uint64_t seed);
  std::optional<AdviceText> Next(const AdviceQuery& query) override;

 private:
  AdviceMode mode_;
  learn::Rng rng_;
};

// A person who knows the gold move and, where the prediction's quadrant is wrong, says which way
// to move it: along the axis where the prediction is farther from gold (x: left/right, z:
// up/down; ties go to x), in a held-out paraphrase ("Shift it down."), once.
class CorrectivePerson : public AdviceSource {
 public:
  explicit CorrectivePerson(uint64_t seed);
  std::optional<AdviceText> Next(const AdviceQuery& query) override;
  // The direction rule on its own.
  static learn::Direction DirectionTowards(const Eigen::Vector3d& from, const Eigen::Vector3d& gold);

 private:
  learn::Rng rng_;
};

// Retry: the agent advises itself with its most likely quadrant; where the person sees the
// resulting prediction in the wrong quadrant and says "retry", the next most likely one, and so
// on, up to `max_tries` quadrants. The ranking is the network's own reference-block softmax
// (learn::RankQuadrants of the unadvised breakdown).
class RetrySource : public AdviceSource {
 public:
  explicit RetrySource(int max_tries = 2) : max_tries_(max_tries) {}
  std::optional<AdviceText> Next(const AdviceQuery& query) override;
  // The most likely quadrant not yet tried (nullopt when all are).
  static std::optional<learn::RegionName> NextQuadrant(const learn::World& world, const learn::BaselinePredictor::Breakdown& b,
                                                       const std::vector<learn::RegionName>& tried);
  // The sentence the agent says to itself about quadrant `q`.
  static AdviceText SentenceFor(learn::RegionName q, learn::Quantity about, AdviceOrigin origin);

 private:
  int max_tries_;
};

// Plans one coordinate of `examples` with `source` (null: none): the network alone, then rounds
// in which the source is asked about every example in order and the examples with new advice
// are replanned (one batched pass per round), until a round gives none (at most `max_rounds`).
std::vector<CoordinatePlan> PlanWithSource(const CoordinateModel& model, const std::vector<const learn::Example*>& examples,
                                           AdviceSource* source, const FollowSettings& follow, int max_rounds = 4);

}  // namespace blocks::agent
