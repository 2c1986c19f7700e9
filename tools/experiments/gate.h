// `blocks compare` and its regression gate, in one place for the program and the Python module:
// two files of per-instruction rows (error_rows.h: eval --json, score.json, simulate's summary.json
// or a folder holding one) paired on the same instructions, each figure's difference with its 95%
// interval by the bootstrap over moves, and, with fail_if_worse, a verdict per figure: NEW (the second
// file) is worse than BASE (the first) when the interval of NEW - BASE lies wholly beyond the margin
// on the worse side. A difference of numerical noise (every instruction's values within kNoiseBlocks)
// is never worse, and never starred.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "blocks/learn/bootstrap.h"

namespace blocks::tools {

enum class Figure { kSourceMedian, kSourceMean, kTargetMedian, kTargetMean, kPlacementMedian, kPlacementMean, kSuccess };
std::string FigureName(Figure f);  // "target-mean"
// Throws std::invalid_argument naming the value and the figures there are.
Figure ParseFigure(const std::string& name);
bool IsPlacementFigure(Figure f);  // placement-median, placement-mean, success: a physics run's

// Block lengths: differences below it on every instruction are numerical noise (a prediction
// moved by 1e-9 m), whatever the bootstrap says. Success's points differ by 0 or 100.
inline constexpr double kNoiseBlocks = 1e-6;
// The gate's defaults: the means (medians move in steps of the middle values and are noisier),
// a tenth of a block length, and one point of percentage for success.
inline constexpr double kDefaultMarginBlocks = 0.10;
inline constexpr double kDefaultSuccessMarginPoints = 1.0;
// Larger margins would pass any model (the board is about 12 block lengths across).
inline constexpr double kMaxMarginBlocks = 10.0;

struct CompareRequest {
  std::filesystem::path base, fresh;  // A and B of the printed table; BASE and NEW of the gate
  std::string model_base, model_fresh;  // "" = the file's first row
  int draws = 2000;
  uint64_t seed = 1;
  bool fail_if_worse = false;
  // Only with fail_if_worse. Figures: default source-mean, target-mean and, when both files hold
  // per-instruction physics, placement-mean and success. Margins: default above.
  std::vector<Figure> figures;
  std::optional<double> margin_blocks, success_margin_points;
};

struct FigureResult {
  Figure figure;
  double a = 0, b = 0;                  // BASE's and NEW's figure (success: percent)
  learn::Interval a_ci, b_ci;
  double difference = 0;                // A - B, as the table prints it
  learn::Interval ci;                   // of A - B
  double p = 1;
  bool excludes_zero = false;           // the interval of A - B excludes 0
  bool noise = false;                   // every instruction's difference below kNoiseBlocks
  bool significant = false;             // excludes_zero and not noise: the table's star
  // The gate (figures it judges only).
  bool gated = false;
  double margin = 0;                    // block lengths, or points for success
  bool worse = false;                   // NEW - BASE wholly beyond the margin on the worse side, not noise
};

struct CompareResult {
  std::vector<FigureResult> figures;    // every figure both files hold, in Figure order
  bool fail_if_worse = false, failed = false;
  nlohmann::json json;                  // what --json writes (and Python returns)
  std::string text;                     // what the command prints
};

// A folder names its score.json, else its summary.json. Throws std::invalid_argument or
// std::runtime_error naming the file, flag or value (files of other instructions, a figure a file
// lacks, a bad margin); nothing is written here.
CompareResult CompareFiles(const CompareRequest& request);
std::filesystem::path ResolveRowsFile(const std::filesystem::path& path);

}  // namespace blocks::tools
