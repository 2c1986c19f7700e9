// A figure over the seeds of one model: their mean and sample standard deviation, the one
// aggregate `eval`, `table` and `cv` report beside the interval over moves (error_rows.h, whose
// rows resample moves once a draw and average over the seeds).
#pragma once

#include <cmath>
#include <vector>

namespace blocks::tools {

struct MeanSd {
  double mean = 0, sd = 0;  // sd 0 for one seed, which has none (the tables show no "±" then)
};

// In this order of operations on purpose: every figure the tables and eval printed was computed so.
inline MeanSd SeedMeanSd(const std::vector<double>& v) {
  MeanSd s;
  for (double x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  if (v.size() > 1) {
    double sq = 0;
    for (double x : v) sq += (x - s.mean) * (x - s.mean);
    s.sd = std::sqrt(sq / static_cast<double>(v.size() - 1));  // sample sd
  }
  return s;
}

}  // namespace blocks::tools
