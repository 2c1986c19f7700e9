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
// before clipping. The gradients come out bit for bit as ClipGlobalNormReference leaves them; the
// norm returned is the reference's where the clipping needed its exact sum (`*summed_exactly`),
// else within about 1e-9 relative of it.
double ClipGlobalNorm(const TensorList<float>& grads, double max_norm, bool* summed_exactly = nullptr);
// The plain version: the squares summed one by one in double (the sum whose rounding fixes the
// scale's float).
double ClipGlobalNormReference(const TensorList<float>& grads, double max_norm);

}  // namespace blocks::learn
