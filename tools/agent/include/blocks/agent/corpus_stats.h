// The corpus at a glance (`blocks data stats`, the Python Corpus.stats()): split sizes, moves,
// tokens, unknown-word rates, and the errors of trivial predictors (the board centre, the train
// split's mean point) as floors every model must beat.
#pragma once

#include <filesystem>

#include <nlohmann/json.hpp>

#include "blocks/learn/data.h"

namespace blocks::agent {

// {"vocabulary", "vocabulary_all_train_words", "min_word_count", "splits": {name: {...}}}; the
// vocabulary is train's words seen at least `min_count` times.
nlohmann::json CorpusStats(const learn::Split& train, const learn::Split& dev, const learn::Split& test, int min_count);

}  // namespace blocks::agent
