#include "blocks/learn/optim.h"

#include <cmath>

namespace blocks::learn {

void AdamState::Init(const TensorList<float>& params) {
  m.clear();
  v.clear();
  for (const auto& p : params) {
    m.push_back(MatF::Zero(p.tensor->rows(), p.tensor->cols()));
    v.push_back(MatF::Zero(p.tensor->rows(), p.tensor->cols()));
  }
  step = 0;
}

void AdamStep(const AdamConfig& config, const TensorList<float>& params,
              const TensorList<float>& grads, AdamState* state) {
  BLOCKS_CHECK(params.size() == grads.size() && params.size() == state->m.size(),
               "Adam: parameter, gradient and moment lists differ in length");
  ++state->step;
  const double bc1 = 1.0 - std::pow(config.beta1, static_cast<double>(state->step));
  const double bc2 = 1.0 - std::pow(config.beta2, static_cast<double>(state->step));
  const float b1 = static_cast<float>(config.beta1);
  const float b2 = static_cast<float>(config.beta2);
  const float step_size = static_cast<float>(config.learning_rate / bc1);
  const float inv_sqrt_bc2 = static_cast<float>(1.0 / std::sqrt(bc2));
  const float eps = static_cast<float>(config.epsilon);
  for (size_t i = 0; i < params.size(); ++i) {
    MatF& p = *params[i].tensor;
    const MatF& g = *grads[i].tensor;
    BLOCKS_CHECK(p.rows() == g.rows() && p.cols() == g.cols(), "Adam: shape mismatch at " + params[i].name);
    auto m = state->m[i].array();
    auto v = state->v[i].array();
    m = b1 * m + (1.0f - b1) * g.array();
    v = b2 * v + (1.0f - b2) * g.array().square();
    p.array() -= step_size * m / (v.sqrt() * inv_sqrt_bc2 + eps);
  }
}

double ClipGlobalNormReference(const TensorList<float>& grads, double max_norm) {
  double sq = 0.0;
  for (const auto& g : grads) sq += g.tensor->cast<double>().squaredNorm();
  const double norm = std::sqrt(sq);
  if (norm > max_norm) {
    const float scale = static_cast<float>(max_norm / (norm + 1e-12));
    for (const auto& g : grads) *g.tensor *= scale;
  }
  return norm;
}

namespace {

// The squares' sum in double with 8 independent partial sums, which the compiler keeps in one
// vector register: no dependency chain of one addition per element. Each square of a float is
// exact in double, so the sum differs from the reference's one-by-one sum only by rounding.
double SquaredSumFast(const TensorList<float>& grads, int64_t* elements) {
  constexpr int kLanes = 8;
  double acc[kLanes] = {};
  int64_t n_all = 0;
  for (const auto& g : grads) {
    const float* x = g.tensor->data();
    const int64_t n = g.tensor->size();
    int64_t i = 0;
    for (; i + kLanes <= n; i += kLanes)
      for (int j = 0; j < kLanes; ++j) {
        const double v = x[i + j];
        acc[j] += v * v;
      }
    for (; i < n; ++i) {
      const double v = x[i];
      acc[0] += v * v;
    }
    n_all += n;
  }
  *elements = n_all;
  double sum = 0.0;
  for (double a : acc) sum += a;
  return sum;
}

}  // namespace

double ClipGlobalNorm(const TensorList<float>& grads, double max_norm, bool* summed_exactly) {
  // Only two things of the sum reach the gradients: whether the norm exceeds `max_norm`, and the
  // float the scale rounds to. Both are settled from a fast sum and a bound on how far the
  // reference's one-by-one sum can be from it; only when the bound leaves either open is the
  // reference's sum formed, so the gradients are bit for bit the reference's (the test holds them
  // to it). The bound: a recursive sum of N non-negative terms is within N u of the exact sum
  // (u = 2^-53), for the reference and for each of the fast sum's lanes; 4 (N + T + 16) u covers
  // both with the tensors' T partial sums and the rounding of Lo and Hi below.
  int64_t n = 0;
  const double fast = SquaredSumFast(grads, &n);
  const double delta = 4.0 * static_cast<double>(n + static_cast<int64_t>(grads.size()) + 16) * 0x1p-53;
  if (std::isfinite(fast) && delta < 1e-3) {
    // The reference's sum lies in [lo, hi]; every step after it (sqrt, +, /, the float
    // conversion) is correctly rounded and so monotone, and maps the interval's ends onto bounds.
    const double lo = fast * (1.0 - delta), hi = fast * (1.0 + delta);
    const double norm_lo = std::sqrt(lo), norm_hi = std::sqrt(hi);
    bool settled = false;
    if (norm_hi <= max_norm) {
      settled = true;  // not clipped
    } else if (norm_lo > max_norm) {
      const float scale_lo = static_cast<float>(max_norm / (norm_hi + 1e-12));
      const float scale_hi = static_cast<float>(max_norm / (norm_lo + 1e-12));
      if (scale_lo == scale_hi) {
        for (const auto& g : grads) *g.tensor *= scale_lo;
        settled = true;
      }
    }
    if (settled) {
      if (summed_exactly != nullptr) *summed_exactly = false;
      return std::sqrt(fast);
    }
  }
  if (summed_exactly != nullptr) *summed_exactly = true;
  return ClipGlobalNormReference(grads, max_norm);
}

}  // namespace blocks::learn
