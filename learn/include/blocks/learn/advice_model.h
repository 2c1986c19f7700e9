// Restrictive advice in the end-to-end model: giving 4-quadrant advice about the coordinate being
// predicted, training with advice on a fresh random half of the examples each epoch, and testing
// as a person would (advice only where the unadvised prediction is in the wrong quadrant).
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

namespace blocks::learn {

enum class AdviceProtocol { kM4, kM5 };
inline constexpr const char* kAdviceSeparator = "|";

// Immutable after construction, so the source and target trainers can share it across threads.
class AdviceSetup {
 public:
  // M5 needs the grounding model (features of every template sentence are tabulated once).
  AdviceSetup(AdviceProtocol protocol, const GroundingModel* grounding);
  AdviceProtocol protocol() const { return protocol_; }
  const GroundingModel* grounding() const { return grounding_; }
  int advice_dim() const { return protocol_ == AdviceProtocol::kM5 ? grounding_->config.fc : 0; }
  // Gives correct quadrant advice about each example's gold coordinate where give[b] is set.
  void AddQuadrantAdvice(const Vocabulary& vocabulary, const std::vector<const Example*>& examples,
                         const std::string& predicts, const std::vector<int>& give, SentenceSet set, Rng* rng,
                         BaselineBatch<float>* batch, std::vector<std::string>* given = nullptr) const;
  // The same with explicit sentences (free text, e.g. typed by a user); "" = no advice.
  void AddSentences(const Vocabulary& vocabulary, const std::vector<std::string>& sentences,
                    BaselineBatch<float>* batch) const;

 private:
  Eigen::VectorXf Features(const std::string& sentence) const;  // frozen features, unit length
  AdviceProtocol protocol_;
  const GroundingModel* grounding_;
  std::map<std::string, Eigen::VectorXf> features_;  // M5: sentence -> frozen features
};

// Sentences whose words M4's vocabulary must hold.
std::vector<std::string> AdviceVocabularySentences();

// Self-generated region belief for the retry protocol: the probability mass the reference-block
// softmax puts on each quadrant once the offset is added (block k's vote lands at world_k +
// offset). Quadrants in decreasing belief. This reads the baseline's own heads instead of the
// paper's separately trained region classifier (M6), so it needs no extra model.
std::vector<std::pair<RegionName, double>> RankQuadrants(const World& world, const BaselinePredictor::Breakdown& b);

// Following by conditioning: the network's own reference-block distribution, restricted to the
// blocks whose vote (position + offset) the grounding model puts inside the advised region
// (p > kFollowConfidence, no margin) and renormalised, gives the point; FollowRestrictiveAdvice
// then makes sure it lies inside with the margin. With no vote inside, it is
// FollowRestrictiveAdvice of the network's prediction. (`eval --follow-style condition`.)
FollowResult FollowByConditioning(const GroundingModel& m, const std::string& advice, const World& world,
                                  const BaselinePredictor::Breakdown& b, double margin = kFollowMargin);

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

enum class AdviceMode { kNone, kWhenWrong, kAlways };

struct AdviceEvalResult {
  ErrorSummary error;          // final predictions
  ErrorSummary network;        // the same with the network's advised predictions (before following)
  ErrorSummary without;        // before any advice
  int advised = 0;             // instructions that got advice
  int inside = 0;              // advised final predictions inside the advised quadrant
  int inside_network = 0;      // the same for the network's advised predictions, before following
  int followed_moved = 0;      // advised predictions moved by FollowRestrictiveAdvice
  std::vector<int> advised_mask;  // per instruction
  std::vector<std::string> advice;  // per instruction: the sentence given ("" = none)
  Eigen::Matrix3Xd predictions;     // (3, N) m, final
  double inside_rate() const { return advised > 0 ? static_cast<double>(inside) / advised : 0.0; }
  double inside_network_rate() const { return advised > 0 ? static_cast<double>(inside_network) / advised : 0.0; }
};

// Test-time protocol on `split` with held-out paraphrase sentences (SentenceSet::kTest). With
// `follow` (a restrictive grounding model), each advised prediction then follows its advice
// (FollowRestrictiveAdvice): the agent checks its answer against what it was told.
AdviceEvalResult EvaluateWithAdvice(const BaselineModel& model, const AdviceSetup& setup, const Split& split,
                                    AdviceMode mode, uint64_t seed, const GroundingModel* follow = nullptr,
                                    const FollowOptions& options = {});

}  // namespace blocks::learn
