// Advice in the end-to-end model: giving 4-quadrant advice about the coordinate being predicted,
// training with advice on a fresh random half of the examples each epoch (the test-time protocols
// live in the agent layer, tools/agent).
//   M5: the advice sentence goes through the frozen pre-trained grounding model; its (F) features
//       enter the end-to-end model through an FC layer added to the last hidden state.
//   M4: the same sentences without pre-training: their tokens follow the instruction's, after a
//       separator "|", and the end-to-end model learns to read them jointly.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "blocks/learn/baseline.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/metric.h"
#include "blocks/learn/region_classifier.h"

namespace blocks::learn {


// Immutable after construction, so the source and target trainers can share it across threads.
class AdviceSetup {
 public:
  // M5 needs the restrictive grounding model, M6 the corrective one (features of every template
  // sentence are tabulated once); M4 none. Throws std::invalid_argument otherwise.
  AdviceSetup(AdviceProtocol protocol, const GroundingModel* grounding);
  AdviceProtocol protocol() const { return protocol_; }
  const GroundingModel* grounding() const { return grounding_; }
  // The network reads features of the frozen grounding model (M5, M6), not advice tokens (M4).
  bool TakesFeatures() const { return protocol_ == AdviceProtocol::kM5 || protocol_ == AdviceProtocol::kM6; }
  int advice_dim() const { return TakesFeatures() ? grounding_->config.fc : 0; }
  // Gives correct quadrant advice about each example's gold coordinate where give[b] is set.
  void AddQuadrantAdvice(const Vocabulary& vocabulary, const std::vector<const Example*>& examples,
                         Quantity predicts, const std::vector<int>& give, SentenceSet set, Rng* rng,
                         BaselineBatch<float>* batch, std::vector<std::string>* given = nullptr) const;
  // M6: corrective advice in direction `directions[b]` where give[b] is set.
  void AddCorrectiveAdvice(const std::vector<Direction>& directions, const std::vector<int>& give, SentenceSet set,
                           Rng* rng, BaselineBatch<float>* batch) const;
  // The same with explicit sentences; "" = no advice.
  void AddSentences(const Vocabulary& vocabulary, const std::vector<std::string>& sentences,
                    BaselineBatch<float>* batch) const;
  // M5, M6: advice already read by this setup's grounding model; nullptr = none.
  void AddAdvice(const std::vector<const GroundedAdvice*>& advice, BaselineBatch<float>* batch) const;

 private:
  static Eigen::VectorXf Normalised(const Eigen::VectorXf& features);  // unit length
  Eigen::VectorXf Features(const std::string& sentence) const;  // frozen features, unit length
  AdviceProtocol protocol_;
  const GroundingModel* grounding_;
  std::map<std::string, Eigen::VectorXf> features_;  // M5: sentence -> frozen features
};


// A network's own region belief: the probability mass its reference-block softmax puts on each
// quadrant (index QuadrantIndex) where block k's vote lands, its proposal (kReferenceMixture) or
// world_k + offset (kRegression). Sums to 1 over the world's blocks. With a no-person model (auto)
// this is the region belief M7 and M8 self-generate advice from (agent::QuadrantRanker); the
// paper's is a separately trained region classifier.
std::array<double, kNumQuadrants> QuadrantMass(const World& world, const BaselinePredictor::Breakdown& b);
// The quadrants by QuadrantMass, in decreasing belief (ties: QuadrantIndex order).
std::vector<std::pair<RegionName, double>> RankQuadrants(const World& world, const BaselinePredictor::Breakdown& b);

// Following by conditioning: the network's own reference-block distribution, restricted to the
// blocks whose vote (position + offset) the grounding model puts inside the advised region
// (p > kFollowConfidence, no margin) and renormalised, gives the point; FollowRestrictiveAdvice
// then makes sure it lies inside with the margin. With no vote inside, it is
// FollowRestrictiveAdvice of the network's prediction. (`eval --follow-style condition`.)
FollowResult FollowByConditioning(const GroundedAdvice& advice, const World& world, const BaselinePredictor::Breakdown& b,
                                  double margin = kFollowMargin);

enum class FollowStyle { kProject, kCondition };
// How the agent follows its advice: the style, and the margin (m) a followed point keeps inside
// the region (FollowRestrictiveAdvice).
struct FollowOptions {
  FollowStyle style = FollowStyle::kProject;
  double margin = kFollowMargin;  // m
  // Ablation: follow from the board centre (x = z = 0, the network's height) instead of the
  // network's advised point, to measure what the network adds beyond the advised region.
  bool from_board_centre = false;
};

}  // namespace blocks::learn
