// Small helpers shared by the subcommands.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include "blocks/learn/advice_model.h"
#include "blocks/learn/baseline.h"
#include "blocks/learn/data.h"
#include "blocks/learn/metric.h"

namespace blocks::tools {

// "--data" as given (empty = not given) resolved through FindDataDir.
std::filesystem::path ResolveData(const std::string& flag);

std::string FormatDuration(double seconds);  // "1m05s"
// Threads for single-instruction prediction (see learn::LstmEngine): 2 where the machine has them;
// the result does not depend on it.
int InteractiveThreads();

// Source and target models of one trained set (`DIR/source.blkm`, `DIR/target.blkm`).
struct ModelPair {
  std::filesystem::path dir;
  learn::BaselineModel source;
  learn::BaselineModel target;
};
ModelPair LoadModelPair(const std::filesystem::path& dir);

// The advice machinery of an advice model pair (M4, M5); null setup for a plain baseline. For M5
// the frozen grounding model is `DIR/restrictive.blkm`, checked against the fingerprint the
// end-to-end models were trained with.
struct AdviceContext {
  std::unique_ptr<learn::GroundingModel> grounding;
  std::unique_ptr<learn::AdviceSetup> setup;
};
AdviceContext LoadAdvice(const ModelPair& models);
// A corrective grounding model for "move it down" (any model pair can take it: it acts on the
// predicted coordinate): `file` if given, else `DIR/corrective.blkm` if present, else null.
std::unique_ptr<learn::GroundingModel> LoadCorrective(const ModelPair& models, const std::string& file);

struct PairScore {
  learn::ErrorSummary source;
  learn::ErrorSummary target;
};
PairScore ScorePair(const ModelPair& models, const learn::Split& split);

// Published numbers of the paper's Table 1, for reference rows.
struct PaperRow {
  const char* id;
  const char* label;
  double source_median, source_mean, target_median, target_mean;
};
const std::optional<PaperRow> FindPaperRow(const std::string& id);

}  // namespace blocks::tools
