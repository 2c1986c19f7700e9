// Adam and global-norm gradient clipping.
#pragma once

#include <cstdint>

#include "blocks/learn/tensor.h"

namespace blocks::learn {

struct AdamConfig {
  double learning_rate = 0.001;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double epsilon = 1e-8;
};

struct AdamState {
  std::vector<MatF> m;  // first moments, shaped like the parameters
  std::vector<MatF> v;  // second moments
  int64_t step = 0;
  void Init(const TensorList<float>& params);
};

// One update. `params` and `grads` are parallel lists of equal shapes.
void AdamStep(const AdamConfig& config, const TensorList<float>& params,
              const TensorList<float>& grads, AdamState* state);

// Scales all gradients so that their joint L2 norm is at most `max_norm`; returns the norm
// before clipping.
double ClipGlobalNorm(const TensorList<float>& grads, double max_norm);

}  // namespace blocks::learn
