// Fuzz target: a predictions file (what `blocks score` reads) checked against a small split of
// five instructions. Any input must load or throw std::runtime_error (a message naming file and
// line); what loads must score to finite errors.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "blocks/agent/predictions.h"

namespace {

const blocks::learn::Split& FiveInstructions() {
  static const blocks::learn::Split split = [] {
    blocks::learn::Split s;
    s.name = "test";
    for (int i = 0; i < 5; ++i) {
      blocks::learn::Example ex;
      ex.world.num_blocks = 1;
      ex.source = Eigen::Vector3d(0.1 * i, 0.0762, -0.1 * i);
      ex.target = Eigen::Vector3d(-0.1 * i, 0.0762, 0.1 * i);
      s.examples.push_back(ex);
    }
    return s;
  }();
  return split;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace agent = blocks::agent;
  const std::string text(reinterpret_cast<const char*>(data), size);
  // The first byte chooses whether a partial file is allowed, so both paths are fuzzed.
  const bool allow_partial = size > 0 && (data[0] & 1);
  try {
    const agent::PredictionSet set = agent::ParsePredictionsText(text, "fuzz.jsonl", FiveInstructions(), allow_partial);
    if (set.Count() < 1 || (!allow_partial && set.Count() != 5)) __builtin_trap();
    const agent::PredictionScore score = agent::ScorePredictions(set, FiveInstructions());
    for (const double e : score.source_errors)
      if (!std::isfinite(e)) __builtin_trap();
    for (const double e : score.target_errors)
      if (!std::isfinite(e)) __builtin_trap();
  } catch (const std::runtime_error&) {
  }
  return 0;
}
