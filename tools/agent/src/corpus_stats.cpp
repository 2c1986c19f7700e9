#include "blocks/agent/corpus_stats.h"

#include "blocks/learn/metric.h"
#include "blocks/learn/tokenizer.h"
#include "blocks/learn/train.h"

namespace blocks::agent {

namespace {

learn::ErrorSummary ConstantError(const learn::Split& split, const Eigen::Vector3d& point, bool source) {
  std::vector<double> e;
  for (const auto& ex : split.examples) e.push_back(learn::BlockDistance(point, source ? ex.source : ex.target));
  return learn::Summarize(e);
}

}  // namespace

nlohmann::json CorpusStats(const learn::Split& train, const learn::Split& dev, const learn::Split& test, int min_count) {
  const learn::Vocabulary vocab = learn::BuildVocabulary(train, min_count);
  const learn::Vocabulary full = learn::BuildVocabulary(train, 1);
  nlohmann::json j;
  j["min_word_count"] = min_count;
  j["vocabulary"] = vocab.size();
  j["vocabulary_all_train_words"] = full.size();
  Eigen::Vector3d train_source = Eigen::Vector3d::Zero(), train_target = Eigen::Vector3d::Zero();
  for (const auto& ex : train.examples) {
    train_source += ex.source;
    train_target += ex.target;
  }
  train_source /= static_cast<double>(train.examples.size());
  train_target /= static_cast<double>(train.examples.size());
  const Eigen::Vector3d centre(0.0, learn::kBlockSide / 2, 0.0);  // a block resting at the table centre
  for (const learn::Split* s : {&train, &dev, &test}) {
    long tokens = 0, unknown = 0, unknown_full = 0;
    for (const auto& ex : s->examples) {
      for (const auto& w : learn::Tokenize(ex.instruction)) {
        ++tokens;
        unknown += vocab.Id(w) == learn::Vocabulary::kUnknown;
        unknown_full += full.Id(w) == learn::Vocabulary::kUnknown;
      }
    }
    nlohmann::json sj;
    sj["instructions"] = s->examples.size();
    sj["moves"] = s->moves.size();
    sj["tokens"] = tokens;
    sj["unknown_rate"] = static_cast<double>(unknown) / static_cast<double>(tokens);
    sj["unseen_word_rate"] = static_cast<double>(unknown_full) / static_cast<double>(tokens);
    auto summ = [](const learn::ErrorSummary& e) { return nlohmann::json{{"mean", e.mean}, {"median", e.median}}; };
    sj["board_centre"] = {{"source", summ(ConstantError(*s, centre, true))},
                          {"target", summ(ConstantError(*s, centre, false))}};
    sj["train_mean"] = {{"source", summ(ConstantError(*s, train_source, true))},
                        {"target", summ(ConstantError(*s, train_target, false))}};
    j["splits"][s->name] = sj;
  }
  return j;
}

}  // namespace blocks::agent
