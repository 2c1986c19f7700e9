#include "blocks/learn/advice_model.h"

#include <algorithm>
#include <stdexcept>

namespace blocks::learn {

AdviceSetup::AdviceSetup(AdviceProtocol protocol, const GroundingModel* grounding)
    : protocol_(protocol), grounding_(grounding) {
  if (protocol == AdviceProtocol::kNone)
    throw std::invalid_argument(std::string("no advice setup for protocol ") + AdviceProtocolName(protocol));
  if (TakesFeatures()) {
    const GroundingKind want = protocol == AdviceProtocol::kM5 ? GroundingKind::kRestrictive : GroundingKind::kCorrective;
    if (grounding == nullptr || grounding->config.kind != want)
      throw std::invalid_argument(std::string(AdviceProtocolName(protocol)) + " needs a " + GroundingKindName(want) +
                                  " grounding model" + (grounding == nullptr ? "" : std::string(", not a ") +
                                                                                        GroundingKindName(grounding->config.kind) + " one"));
    for (SentenceSet set : {SentenceSet::kTrain, SentenceSet::kTest})
      for (const auto& s : want == GroundingKind::kRestrictive ? AllRestrictiveSentences(set) : AllCorrectiveSentences(set))
        features_[s] = Features(s);
  }
}

Eigen::VectorXf AdviceSetup::Normalised(const Eigen::VectorXf& f) {
  // Unit length: the grounding model's features are large (its coordinates enter scaled up), and
  // a fixed normalisation keeps the fresh FC layer of the end-to-end model in its usual range.
  const float n = f.norm();
  return n > 0 ? Eigen::VectorXf(f / n) : f;
}

Eigen::VectorXf AdviceSetup::Features(const std::string& sentence) const {
  return Normalised(AdviceFeatures(*grounding_, sentence));
}

void AdviceSetup::AddAdvice(const std::vector<const GroundedAdvice*>& advice, BaselineBatch<float>* batch) const {
  const int nb = batch->size();
  BLOCKS_CHECK(static_cast<int>(advice.size()) == nb, "one advice (or none) per example");
  BLOCKS_CHECK(TakesFeatures(), "grounded advice enters M5 and M6 models (M4 reads the sentence's tokens)");
  batch->advice = MatF::Zero(advice_dim(), nb);
  batch->has_advice.assign(static_cast<size_t>(nb), 0);
  for (int b = 0; b < nb; ++b) {
    const GroundedAdvice* a = advice[static_cast<size_t>(b)];
    if (a == nullptr) continue;
    BLOCKS_CHECK(&a->model() == grounding_, "advice read by another grounding model than the setup's");
    BLOCKS_CHECK(a->features().size() == advice_dim(), "advice without features (a disjunction?) given to the network");
    batch->advice.col(b) = Normalised(a->features());
    batch->has_advice[static_cast<size_t>(b)] = 1;
  }
}

void AdviceSetup::AddSentences(const Vocabulary& vocabulary, const std::vector<std::string>& sentences,
                               BaselineBatch<float>* batch) const {
  const int nb = batch->size();
  BLOCKS_CHECK(static_cast<int>(sentences.size()) == nb, "one advice sentence (or \"\") per example");
  if (TakesFeatures()) {
    batch->advice = MatF::Zero(advice_dim(), nb);
    batch->has_advice.assign(static_cast<size_t>(nb), 0);
  }
  for (int b = 0; b < nb; ++b) {
    const std::string& s = sentences[static_cast<size_t>(b)];
    if (s.empty()) continue;
    if (TakesFeatures()) {
      const auto it = features_.find(s);
      batch->advice.col(b) = it != features_.end() ? it->second : Features(s);
      batch->has_advice[static_cast<size_t>(b)] = 1;
    } else {
      auto& tokens = batch->tokens[static_cast<size_t>(b)];
      tokens.push_back(vocabulary.Id(kAdviceSeparator));
      for (int id : vocabulary.Encode(TokenizeAdvice(s))) tokens.push_back(id);
    }
  }
}

void AdviceSetup::AddQuadrantAdvice(const Vocabulary& vocabulary, const std::vector<const Example*>& examples,
                                    Quantity predicts, const std::vector<int>& give, SentenceSet set,
                                    Rng* rng, BaselineBatch<float>* batch, std::vector<std::string>* given) const {
  std::vector<std::string> sentences(examples.size());
  for (size_t b = 0; b < examples.size(); ++b) {
    if (!give[b]) continue;
    sentences[b] = RestrictiveSentence(QuadrantOf(Gold(*examples[b], predicts)), predicts, set, rng);
  }
  AddSentences(vocabulary, sentences, batch);
  if (given != nullptr) *given = sentences;
}

void AdviceSetup::AddCorrectiveAdvice(const std::vector<Direction>& directions, const std::vector<int>& give,
                                      SentenceSet set, Rng* rng, BaselineBatch<float>* batch) const {
  BLOCKS_CHECK(protocol_ == AdviceProtocol::kM6, "corrective advice enters M6 models");
  std::vector<std::string> sentences(directions.size());
  for (size_t b = 0; b < directions.size(); ++b)
    if (give[b]) sentences[b] = CorrectiveSentence(directions[b], set, rng);
  AddSentences(Vocabulary(), sentences, batch);
}

std::array<double, kNumQuadrants> QuadrantMass(const World& world, const BaselinePredictor::Breakdown& b) {
  BLOCKS_CHECK(b.block_probs.size() >= world.num_blocks, "block probabilities shorter than the world");
  const bool proposals = b.proposals.cols() > 0;
  BLOCKS_CHECK(!proposals || b.proposals.cols() >= world.num_blocks, "block proposals shorter than the world");
  std::array<double, kNumQuadrants> mass{};
  for (int k = 0; k < world.num_blocks; ++k) {
    const Eigen::Vector3d vote = proposals ? Eigen::Vector3d(b.proposals.col(k)) : Eigen::Vector3d(world.xyz.col(k) + b.offset);
    mass[static_cast<size_t>(QuadrantIndex(QuadrantOf(vote)))] += b.block_probs(k);
  }
  return mass;
}

std::vector<std::pair<RegionName, double>> RankQuadrants(const World& world, const BaselinePredictor::Breakdown& b) {
  return RankedQuadrants(QuadrantMass(world, b));
}

FollowResult FollowByConditioning(const GroundedAdvice& advice, const World& world, const BaselinePredictor::Breakdown& b,
                                  double margin) {
  std::vector<Eigen::Vector3d> votes;
  for (int k = 0; k < world.num_blocks; ++k) votes.push_back(world.xyz.col(k) + b.offset);
  const RegionCheck check = CheckInsideWithMargin(advice, votes, 0.0);
  Eigen::Vector3d point = b.prediction;
  if (check.understood) {
    double mass = 0;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int k = 0; k < world.num_blocks; ++k)
      if (check.accepted[static_cast<size_t>(k)]) {
        mass += b.block_probs(k);
        sum += b.block_probs(k) * votes[static_cast<size_t>(k)];
      }
    if (mass > 0) point = sum / mass;
  }
  FollowResult r = FollowRestrictiveAdvice(advice, point, margin);
  r.moved = r.moved || point != b.prediction;
  return r;
}

}  // namespace blocks::learn
