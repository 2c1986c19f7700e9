// Element-wise activations shared by the training and inference LSTM paths (private header).
#pragma once

#include <Eigen/Core>

namespace blocks::learn {

// sigmoid(x) = (1 + tanh(x/2)) / 2: Eigen vectorises tanh.
template <typename Derived>
void SigmoidInPlace(Eigen::MatrixBase<Derived>&& a) {
  using T = typename Derived::Scalar;
  a = (T(0.5) * (T(0.5) * a.array()).tanh() + T(0.5)).matrix();
}

}  // namespace blocks::learn
