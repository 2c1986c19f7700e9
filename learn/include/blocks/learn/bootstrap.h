// Confidence intervals of the error metric and paired comparisons of two models, by a percentile
// bootstrap that resamples moves. A move's instructions (9 in the corpus) share a board and a gold
// answer, so their errors are far from independent: resampling single instructions would give
// intervals that are too narrow (tests/learn/test_bootstrap.cpp measures how much).
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "blocks/learn/data.h"
#include "blocks/learn/metric.h"

namespace blocks::learn {

// [begin, end) into a list of per-instruction values: the units resampled together. Valid
// clusters are non-empty, in order, and cover [0, n) exactly.
using Clusters = std::vector<std::pair<int, int>>;
// Throws std::invalid_argument naming the first cluster that breaks the rule, or the count.
void CheckClusters(const Clusters& clusters, size_t n);

// A split's moves (Split::moves): the 9 instructions of a move form one cluster.
Clusters MoveClusters(const Split& split);
// Every instruction its own cluster (the ordinary, unclustered bootstrap; for comparison only).
Clusters SingletonClusters(int n);

struct Interval {
  double lo = 0, hi = 0;
};
inline bool ExcludesZero(const Interval& i) { return i.lo > 0 || i.hi < 0; }

struct BootstrapOptions {
  int draws = 2000;
  uint64_t seed = 1;
  double level = 0.95;
};

struct ErrorEstimate {
  ErrorSummary point;  // median and mean, each averaged over the seeds (one seed: learn::Summarize)
  Interval median_ci, mean_ci;
};

// How every function here draws (reproducible anywhere: the project's Rng, no std distribution):
// one learn::Rng(options.seed); draw b = 1..draws picks K clusters with replacement, K = the number
// of clusters, as K successive Rng::Below(K). The resample is the picked clusters' values together
// (its size the sum of their sizes); its median is that of learn::Summarize (the mean of the two
// middle values for an even size), its mean the plain mean. With several seeds (errors_by_seed[s]
// are the errors of seed s on the same instructions), each draw's statistic is the average over
// the seeds of the statistic of the same resample of moves. The interval is the percentile one:
// the (1 - level) / 2 and (1 + level) / 2 quantiles of the draws' statistics (linear interpolation
// between order statistics, "type 7"). One index draw serves every statistic of a call.
//
// Throws std::invalid_argument naming the values: no seeds or no errors, seeds of different sizes,
// a non-finite error, clusters that do not cover [0, n) exactly in order, draws < 1 or a level
// outside (0, 1).
ErrorEstimate BootstrapErrors(const std::vector<std::vector<double>>& errors_by_seed, const Clusters& clusters,
                              const BootstrapOptions& options = {});
inline ErrorEstimate BootstrapErrors(const std::vector<double>& errors, const Clusters& clusters,
                                     const BootstrapOptions& options = {}) {
  return BootstrapErrors(std::vector<std::vector<double>>{errors}, clusters, options);
}

// A - B of two models' errors on the same instructions (each with its own number of seeds).
struct Difference {
  double median = 0, mean = 0;  // point(A) - point(B), each averaged over its seeds
  Interval median_ci, mean_ci;
  // Two-sided p-value of "no difference", from the draws' differences d_b (the same move draw for A
  // and B): p = min(1, 2 * min(1 + #{d_b <= 0}, 1 + #{d_b >= 0}) / (draws + 1)). The +1s keep p
  // above 0 (the smallest is 2 / (draws + 1)); equal inputs give d_b = 0 for every draw, so p = 1.
  double median_p = 1, mean_p = 1;
};
Difference BootstrapDifference(const std::vector<std::vector<double>>& a_by_seed,
                               const std::vector<std::vector<double>>& b_by_seed, const Clusters& clusters,
                               const BootstrapOptions& options = {});

}  // namespace blocks::learn
