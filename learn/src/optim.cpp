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

double ClipGlobalNorm(const TensorList<float>& grads, double max_norm) {
  double sq = 0.0;
  for (const auto& g : grads) sq += g.tensor->cast<double>().squaredNorm();
  const double norm = std::sqrt(sq);
  if (norm > max_norm) {
    const float scale = static_cast<float>(max_norm / (norm + 1e-12));
    for (const auto& g : grads) *g.tensor *= scale;
  }
  return norm;
}

}  // namespace blocks::learn
