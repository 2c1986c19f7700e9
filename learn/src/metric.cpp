#include "blocks/learn/metric.h"

#include <algorithm>
#include <stdexcept>

#include "blocks/learn/data.h"

namespace blocks::learn {

double BlockDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return (a - b).norm() / kBlockSide;
}

ErrorSummary Summarize(std::vector<double> errors) {
  if (errors.empty()) throw std::invalid_argument("Summarize: no errors to summarise");
  ErrorSummary s;
  s.n = static_cast<int>(errors.size());
  double sum = 0.0;
  for (double e : errors) sum += e;
  s.mean = sum / s.n;
  std::sort(errors.begin(), errors.end());
  const size_t mid = errors.size() / 2;
  s.median = errors.size() % 2 == 1 ? errors[mid] : 0.5 * (errors[mid - 1] + errors[mid]);
  return s;
}

}  // namespace blocks::learn
