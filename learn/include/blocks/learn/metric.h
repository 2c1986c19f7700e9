// The literature's error metric: Euclidean distance in block lengths.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "blocks/learn/eigen_abi.h"  // the alignment the libraries were built with, checked

namespace blocks::learn {

// ||a - b|| / 0.1524 m.
double BlockDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

struct ErrorSummary {
  double mean = 0.0;
  double median = 0.0;
  int n = 0;
};

// Mean and median (mean of the two middle values for an even count). Throws on an empty list.
ErrorSummary Summarize(std::vector<double> errors);

}  // namespace blocks::learn
