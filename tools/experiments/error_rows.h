// The rows of error figures that `eval` prints and writes (and `score` is to): a model's
// per-instruction source and target errors -> median and mean, each with its 95% interval by
// resampling moves (learn::BootstrapErrors), printed as "2.13 [1.86, 2.42]" and written as
//   {"median": 2.13, "median_ci95": [1.86, 2.42], "mean": ..., "mean_ci95": [...], "errors": [...]}
// beside the file's "split", "n", "data_crc32" and "clusters" (the split's moves, [begin, end)).
// `compare` reads such files back (ReadErrorFile); the format lives here only.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "blocks/learn/bootstrap.h"
#include "blocks/learn/data.h"
#include "experiments/paper_rows.h"

namespace blocks::tools {

// One coordinate of a row.
struct ErrorSide {
  std::vector<std::vector<double>> errors_by_seed;  // [seed][instruction], block lengths
  learn::ErrorEstimate estimate;                    // point (averaged over seeds) and 95% intervals over moves
};

struct ErrorRow {
  std::string label;  // as printed
  ErrorSide source, target;
};

// Both coordinates' estimates (one move draw per coordinate, `options`' seed). One seed: pass
// {errors}. Throws std::invalid_argument as learn::BootstrapErrors does.
ErrorRow MakeErrorRow(std::string label, std::vector<std::vector<double>> source_by_seed,
                      std::vector<std::vector<double>> target_by_seed, const learn::Clusters& clusters,
                      const learn::BootstrapOptions& options = {});

// {"source": ErrorSideJson(source), "target": ErrorSideJson(target)}: merge a row's own fields
// ("model", "dir", ...) into it. ErrorSideJson writes the median, mean, their "_ci95" and the
// per-instruction "errors" (one seed) or "errors_by_seed" (several).
nlohmann::json ErrorRowJson(const ErrorRow& row);
nlohmann::json ErrorSideJson(const ErrorSide& side);
nlohmann::json IntervalJson(const learn::Interval& ci);  // [lo, hi]
// A paired difference as `table` and `cv` write it: {"median": F, "mean": F}, each F
// {"difference", "ci95", "p", "excludes_zero"}.
nlohmann::json DifferenceJson(const learn::Difference& d);
// Its four cells of a markdown row (source and target of `difference_json`, which holds
// "source" and "target" DifferenceJson's), each " +0.12 [-0.01, +0.25] * |" ('*': excludes 0).
std::string DifferenceCells(const nlohmann::json& difference_json);

// The file's fields beside "rows": {"split", "n", "data_crc32", "clusters"}.
nlohmann::json ErrorFileJson(const learn::Split& split);

// Printing: the label padded to kErrorLabelWidth, then source median, source mean, target median,
// target mean, each "2.13 [1.86, 2.42]" (with `sd`, the 4 seeds' sds: "2.13+-0.05 [1.86, 2.42]").
// No newline; a caller appends its own columns (advised counts).
inline constexpr int kErrorLabelWidth = 34;
// The largest per-instruction error a rows file may hold, in block lengths: the table is about 13
// block lengths wide, and a prediction file's points lie within 100 m (656 block lengths) of it.
// Beyond it a value is a broken file, and its sums would overflow the intervals.
inline constexpr double kMaxErrorBlocks = 1e6;
std::string FormatErrorRow(const ErrorRow& row, const double* sd = nullptr);
std::string FormatEstimate(double point, const learn::Interval& ci);  // "2.13 [1.86, 2.42]"
std::string ErrorTableHeader();                                        // two lines, each ending in '\n'
std::string FormatPaperErrorRow(const PaperRow& row);                  // a published row in the same columns

// A file written with ErrorFileJson and rows of ErrorRowJson, read back and checked: the split,
// its size, clusters covering [0, n), and each row's "model" and per-instruction errors (n finite
// numbers per side, their median and mean those the row states). Throws std::runtime_error naming
// the file and the field.
struct ErrorFile {
  std::filesystem::path file;
  std::string split;
  int n = 0;
  int64_t data_crc32 = -1;  // -1: not recorded
  learn::Clusters clusters;
  std::vector<int64_t> indices;  // the split's instructions the rows are of (0..n-1 unless a partial score says otherwise)
  struct Row {
    std::string model;
    std::string dir;  // the model folder the row is of, when the file names it (eval's "dir")
    std::vector<double> source, target;  // per instruction
    // Physics runs (score --physics, simulate): the placement error vs gold per instruction, and
    // success (agent/success.h) and the right block per instruction as 100 or 0 points; empty when
    // the file has none (eval, a score without --physics).
    std::vector<double> placement, success, right_block;
  };
  std::vector<Row> rows;
};
// A row's "placement" is read as "source" is; its "success" and "right_block" are
// {"per_instruction": [n booleans], "count", "rate_percent", ...} (PhysicsRowJson), checked alike.
ErrorFile ReadErrorFile(const std::filesystem::path& file);
// Throws std::runtime_error naming both files when they are not of the same split, size, data or
// clusters (a paired comparison needs the same instructions).
void CheckSameInstructions(const ErrorFile& a, const ErrorFile& b);

}  // namespace blocks::tools
