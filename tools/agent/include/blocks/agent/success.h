// Whether a move succeeded, defined once: the block that was moved is the gold source block and it
// came to rest within kSuccessRadiusBlocks (1 block length) of the gold target. "Placement vs gold"
// alone ignores which block moved (a wrong block put down near the gold target scores well); the
// success rate counts only the right block at the right place. Its rate over a batch of moves, and
// the right-block rate (grasped block = gold block) on its own, each with a 95% interval by the
// project's bootstrap (learn/bootstrap.h: a move's instructions resampled together).
#pragma once

#include <vector>

#include "blocks/learn/bootstrap.h"

namespace blocks::agent {

struct MoveRecord;

// Block lengths: the gold target's neighbourhood a moved block must come to rest in.
inline constexpr double kSuccessRadiusBlocks = 1.0;

// Need the record's gold move (std::logic_error otherwise, as MoveRecord's errors do).
bool RightBlock(const MoveRecord& record);  // the grasped block is the gold block
bool Succeeded(const MoveRecord& record);   // RightBlock and rest within kSuccessRadiusBlocks of the gold target

// A share of moves with its interval, in percentage points.
struct RateEstimate {
  int count = 0, n = 0;
  double percent = 0;     // 100 * count / n
  learn::Interval ci95;   // points of percentage
};

// The records' moves as clusters of their positions in `records` (consecutive records of one task
// and move, as learn::Split::moves groups a split's instructions). `records` in index order.
learn::Clusters MoveClustersOf(const std::vector<MoveRecord>& records);
// Per record 100 (true) or 0 (false): a rate's per-instruction values, which a paired comparison
// (blocks compare) resamples as it resamples errors.
std::vector<double> SuccessPoints(const std::vector<MoveRecord>& records);
std::vector<double> RightBlockPoints(const std::vector<MoveRecord>& records);
// The mean of such values with its interval over `clusters` (learn::BootstrapErrors' mean, default
// draws and seed). Throws std::invalid_argument for no values or clusters that do not cover them.
RateEstimate EstimateRate(const std::vector<double>& points, const learn::Clusters& clusters);

}  // namespace blocks::agent
