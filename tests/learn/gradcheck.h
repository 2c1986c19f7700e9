// Central finite differences in double precision against a hand-written backward pass.
// Tolerance: |analytic - numeric| <= kAbsTol + kRelTol * max(|analytic|, |numeric|), with step
// kStep. On failure the worst entry (tensor, index) and both values are printed.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <sstream>

#include "blocks/learn/tensor.h"

namespace blocks::learn::testing {

inline constexpr double kStep = 1e-5;
inline constexpr double kAbsTol = 1e-7;
inline constexpr double kRelTol = 1e-5;

// `loss()` recomputes the scalar from the current values of `params`; `grads` holds the analytic
// gradient (same order and shapes).
inline void ExpectGradientsMatch(const TensorList<double>& params, const TensorList<double>& grads,
                                 const std::function<double()>& loss) {
  ASSERT_EQ(params.size(), grads.size());
  double worst_ratio = 0.0;
  std::string worst;
  int checked = 0;
  for (size_t t = 0; t < params.size(); ++t) {
    MatD& p = *params[t].tensor;
    const MatD& g = *grads[t].tensor;
    ASSERT_EQ(p.rows(), g.rows()) << params[t].name;
    ASSERT_EQ(p.cols(), g.cols()) << params[t].name;
    for (Eigen::Index i = 0; i < p.size(); ++i) {
      const double saved = p.data()[i];
      p.data()[i] = saved + kStep;
      const double up = loss();
      p.data()[i] = saved - kStep;
      const double down = loss();
      p.data()[i] = saved;
      const double numeric = (up - down) / (2 * kStep);
      const double analytic = g.data()[i];
      const double bound = kAbsTol + kRelTol * std::max(std::abs(analytic), std::abs(numeric));
      const double ratio = std::abs(analytic - numeric) / bound;
      ++checked;
      if (ratio > worst_ratio) {
        worst_ratio = ratio;
        std::ostringstream os;
        os << params[t].name << "[" << i % p.rows() << "," << i / p.rows() << "]: analytic " << analytic
           << " numeric " << numeric;
        worst = os.str();
      }
    }
  }
  EXPECT_LE(worst_ratio, 1.0) << "worst entry of " << checked << ": " << worst << " (tolerance " << kAbsTol
                              << " + " << kRelTol << " * max(|a|,|n|))";
  EXPECT_GT(checked, 0);
}

inline MatD RandomMat(int rows, int cols, Rng* rng, double scale = 1.0) {
  MatD m(rows, cols);
  FillUniform(&m, -scale, scale, rng);
  return m;
}

}  // namespace blocks::learn::testing
