// Predictions of any model, as a file: JSON Lines, one line per instruction of a split,
//   {"split": "test", "index": 17, "source": [x, y, z], "target": [x, y, z]}
// in metres in the corpus's frame (`index` is the instruction's position in the split, as `eval`
// numbers it). An optional "grasp": [x, y, z] says where a move grasps when that is not the
// source point (a block-choice network's likeliest block: CoordinatePlan::GraspPoint); physics
// then lifts the block nearest it. `blocks score` reads such a file, `blocks eval
// --predictions-out` writes one.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "blocks/agent/plan.h"
#include "blocks/learn/data.h"
#include "blocks/learn/metric.h"

namespace blocks::agent {

struct Prediction {
  int index = -1;
  Eigen::Vector3d source = Eigen::Vector3d::Zero();  // m
  Eigen::Vector3d target = Eigen::Vector3d::Zero();  // m
  std::optional<Eigen::Vector3d> grasp;              // m
  int line = 0;                                      // 1-based line in its file
};

// A coordinate beyond this is no point on this table but a unit or parse error: refused.
inline constexpr double kMaxPredictionMagnitude = 100.0;  // m

struct PredictionSet {
  std::filesystem::path file;
  std::string split;
  size_t split_size = 0;
  std::vector<std::optional<Prediction>> by_index;  // split_size entries; nullopt: not predicted
  uint32_t checksum = 0;                            // CRC-32 of the file's bytes
  int Count() const;
  std::vector<int> Missing() const;
};

// Reads and checks a predictions file against the split it claims. Throws std::runtime_error
// naming FILE:LINE for malformed JSON, duplicate keys, unknown or missing fields, another split,
// an index out of range or given twice, coordinates that are not three finite numbers or lie
// beyond kMaxPredictionMagnitude; and, unless `allow_partial`, for instructions without a
// prediction (naming how many and the first few).
PredictionSet ReadPredictions(const std::filesystem::path& file, const learn::Split& split, bool allow_partial);
// The same checks on a file's text already read (`file` names it in messages; the fuzz target's way in).
PredictionSet ParsePredictionsText(const std::string& text, const std::filesystem::path& file, const learn::Split& split,
                                   bool allow_partial);

// "3, 17, 402, 500, 611, ...": the first five of a list of instructions, for messages.
std::string FirstFew(const std::vector<int>& indices);

// One line of the file (with a trailing newline).
std::string PredictionLine(const std::string& split, int index, const Eigen::Vector3d& source,
                           const Eigen::Vector3d& target, const std::optional<Eigen::Vector3d>& grasp);

// The plan of a predicted move: its points, no advice (the grasp point where given).
MovePlan PointPlan(const Eigen::Vector3d& source, const Eigen::Vector3d& target,
                   const std::optional<Eigen::Vector3d>& grasp = std::nullopt);

// Whether a point lies off the table (|x| or |z| beyond learn::kMaxAbsXZ) or below it or above the
// tallest stack it holds (learn::kMaxHeight): still scored, but counted and named.
bool OffTheBoard(const Eigen::Vector3d& p);

}  // namespace blocks::agent

namespace blocks::agent {

// A prediction set scored against its split's gold moves.
struct PredictionScore {
  std::vector<int> indices;                          // the instructions scored, ascending
  std::vector<double> source_errors, target_errors;  // block lengths, per scored instruction
  learn::ErrorSummary source, target;
  // Scored instructions whose predicted point lies off the board (OffTheBoard).
  std::vector<int> source_off_board, target_off_board;
};
PredictionScore ScorePredictions(const PredictionSet& predictions, const learn::Split& split);

}  // namespace blocks::agent
