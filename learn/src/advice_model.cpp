#include "blocks/learn/advice_model.h"

#include <algorithm>
#include <stdexcept>

namespace blocks::learn {

AdviceSetup::AdviceSetup(AdviceProtocol protocol, const GroundingModel* grounding)
    : protocol_(protocol), grounding_(grounding) {
  if (protocol == AdviceProtocol::kM5) {
    if (grounding == nullptr) throw std::invalid_argument("M5 needs a restrictive grounding model");
    if (grounding->config.kind != GroundingKind::kRestrictive)
      throw std::invalid_argument("M5 needs a restrictive grounding model, not a corrective one");
    for (SentenceSet set : {SentenceSet::kTrain, SentenceSet::kTest})
      for (const auto& s : AllRestrictiveSentences(set)) features_[s] = Features(s);
  }
}

std::vector<std::string> AdviceVocabularySentences() {
  std::vector<std::string> out = AllRestrictiveSentences(SentenceSet::kTrain);
  out.push_back(kAdviceSeparator);
  out.push_back(kAdviceSeparator);
  return out;
}

Eigen::VectorXf AdviceSetup::Features(const std::string& sentence) const {
  // Unit length: the grounding model's features are large (its coordinates enter scaled up), and
  // a fixed normalisation keeps the fresh FC layer of the end-to-end model in its usual range.
  Eigen::VectorXf f = AdviceFeatures(*grounding_, sentence);
  const float n = f.norm();
  return n > 0 ? Eigen::VectorXf(f / n) : f;
}

void AdviceSetup::AddSentences(const Vocabulary& vocabulary, const std::vector<std::string>& sentences,
                               BaselineBatch<float>* batch) const {
  const int nb = batch->size();
  BLOCKS_CHECK(static_cast<int>(sentences.size()) == nb, "one advice sentence (or \"\") per example");
  if (protocol_ == AdviceProtocol::kM5) {
    batch->advice = MatF::Zero(advice_dim(), nb);
    batch->has_advice.assign(static_cast<size_t>(nb), 0);
  }
  for (int b = 0; b < nb; ++b) {
    const std::string& s = sentences[static_cast<size_t>(b)];
    if (s.empty()) continue;
    if (protocol_ == AdviceProtocol::kM5) {
      const auto it = features_.find(s);
      batch->advice.col(b) = it != features_.end() ? it->second : Features(s);
      batch->has_advice[static_cast<size_t>(b)] = 1;
    } else {
      auto& tokens = batch->tokens[static_cast<size_t>(b)];
      tokens.push_back(vocabulary.Id(kAdviceSeparator));
      for (int id : vocabulary.Encode(Tokenize(s))) tokens.push_back(id);
    }
  }
}

void AdviceSetup::AddQuadrantAdvice(const Vocabulary& vocabulary, const std::vector<const Example*>& examples,
                                    const std::string& predicts, const std::vector<int>& give, SentenceSet set,
                                    Rng* rng, BaselineBatch<float>* batch, std::vector<std::string>* given) const {
  std::vector<std::string> sentences(examples.size());
  const AdviceSubject subject = predicts == "source" ? AdviceSubject::kSource : AdviceSubject::kTarget;
  for (size_t b = 0; b < examples.size(); ++b) {
    if (!give[b]) continue;
    const Eigen::Vector3d& gold = predicts == "source" ? examples[b]->source : examples[b]->target;
    sentences[b] = RestrictiveSentence(QuadrantOf(gold), subject, set, rng);
  }
  AddSentences(vocabulary, sentences, batch);
  if (given != nullptr) *given = sentences;
}

std::vector<std::pair<RegionName, double>> RankQuadrants(const World& world, const BaselinePredictor::Breakdown& b) {
  std::vector<std::pair<RegionName, double>> mass = {{RegionName::kUpperLeft, 0.0},
                                                     {RegionName::kUpperRight, 0.0},
                                                     {RegionName::kLowerLeft, 0.0},
                                                     {RegionName::kLowerRight, 0.0}};
  BLOCKS_CHECK(b.block_probs.size() >= world.num_blocks, "block probabilities shorter than the world");
  for (int k = 0; k < world.num_blocks; ++k) {
    const RegionName q = QuadrantOf(world.xyz.col(k) + b.offset);
    for (auto& [name, m] : mass)
      if (name == q) m += b.block_probs(k);
  }
  std::stable_sort(mass.begin(), mass.end(), [](const auto& a, const auto& c) { return a.second > c.second; });
  return mass;
}

FollowResult FollowByConditioning(const GroundingModel& m, const std::string& advice, const World& world,
                                  const BaselinePredictor::Breakdown& b, double margin) {
  std::vector<Eigen::Vector3d> votes;
  for (int k = 0; k < world.num_blocks; ++k) votes.push_back(world.xyz.col(k) + b.offset);
  const RegionCheck check = CheckInsideWithMargin(m, advice, votes, 0.0);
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
  FollowResult r = FollowRestrictiveAdvice(m, advice, point, margin);
  r.moved = r.moved || point != b.prediction;
  return r;
}

AdviceEvalResult EvaluateWithAdvice(const BaselineModel& model, const AdviceSetup& setup, const Split& split,
                                    AdviceMode mode, uint64_t seed, const GroundingModel* follow,
                                    const FollowOptions& options) {
  if (options.from_board_centre && options.style == FollowStyle::kCondition)
    throw std::invalid_argument("following from the board centre ablates projection; conditioning reads no advised point");
  std::vector<const Example*> exs;
  for (const auto& ex : split.examples) exs.push_back(&ex);
  const bool source = model.predicts == "source";
  auto gold = [&](size_t i) -> const Eigen::Vector3d& { return source ? exs[i]->source : exs[i]->target; };
  const BaselinePredictor predictor(model);
  const Eigen::Matrix3Xd first = predictor.Predict(exs);
  std::vector<int> give(exs.size(), 0);
  AdviceEvalResult r;
  for (size_t i = 0; i < exs.size(); ++i) {
    give[i] = mode == AdviceMode::kAlways ||
              (mode == AdviceMode::kWhenWrong && QuadrantOf(first.col(static_cast<Eigen::Index>(i))) != QuadrantOf(gold(i)));
    r.advised += give[i];
  }
  Rng rng(MixSeed({seed, 0xADu}));
  Eigen::Matrix3Xd final_pred = first;
  Eigen::Matrix3Xd network_pred = first;
  r.advice.assign(exs.size(), "");
  if (r.advised > 0) {
    const auto second_b = predictor.PredictBreakdowns(exs, [&](BaselineBatch<float>* batch, size_t offset) {
      const std::vector<const Example*> chunk(exs.begin() + static_cast<std::ptrdiff_t>(offset),
                                              exs.begin() + static_cast<std::ptrdiff_t>(offset) + batch->size());
      const std::vector<int> g(give.begin() + static_cast<std::ptrdiff_t>(offset),
                               give.begin() + static_cast<std::ptrdiff_t>(offset) + batch->size());
      std::vector<std::string> given;
      setup.AddQuadrantAdvice(model.vocabulary, chunk, model.predicts, g, SentenceSet::kTest, &rng, batch, &given);
      for (size_t k = 0; k < given.size(); ++k) r.advice[offset + k] = given[k];
    });
    for (size_t i = 0; i < exs.size(); ++i)
      if (give[i]) {
        const auto col = static_cast<Eigen::Index>(i);
        const Region advised = RegionOf(QuadrantOf(gold(i)));
        Eigen::Vector3d p = second_b[i].prediction;
        network_pred.col(col) = p;
        r.inside_network += advised.Contains(p);
        if (follow != nullptr) {
          if (options.from_board_centre) p = Eigen::Vector3d(0, p.y(), 0);
          const FollowResult f =
              options.style == FollowStyle::kCondition
                  ? FollowByConditioning(*follow, r.advice[i], exs[i]->world, second_b[i], options.margin)
                  : FollowRestrictiveAdvice(*follow, r.advice[i], p, options.margin);
          BLOCKS_CHECK(f.understood, "template advice not understood: '" + r.advice[i] + "' (" + f.reason + ")");
          p = f.point;
          r.followed_moved += f.moved;
        }
        final_pred.col(col) = p;
        r.inside += advised.Contains(p);
      }
  }
  auto summarize = [&](const Eigen::Matrix3Xd& pred) {
    std::vector<double> e;
    for (size_t i = 0; i < exs.size(); ++i) e.push_back(BlockDistance(pred.col(static_cast<Eigen::Index>(i)), gold(i)));
    return Summarize(e);
  };
  r.advised_mask = give;
  r.predictions = final_pred;
  r.without = summarize(first);
  r.network = summarize(network_pred);
  r.error = summarize(final_pred);
  return r;
}

}  // namespace blocks::learn
