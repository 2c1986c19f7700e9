// Matrix aliases, the deterministic random source, and named-tensor lists shared by layers,
// optimisers, gradient checks and model files.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "blocks/learn/eigen_abi.h"  // the alignment the libraries were built with, checked

namespace blocks::learn {

template <typename T>
using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic>;
using MatF = Mat<float>;
using MatD = Mat<double>;
using VecF = Eigen::VectorXf;

// A parameter (or gradient, or optimiser moment) by name; the pointer is non-owning.
template <typename T>
struct TensorRef {
  std::string name;
  Mat<T>* tensor;
};
template <typename T>
using TensorList = std::vector<TensorRef<T>>;

// SplitMix64-seeded xoshiro256**: the same stream on every compiler and standard library, unlike
// std::uniform_real_distribution, so committed golden losses hold everywhere.
class Rng {
 public:
  explicit Rng(uint64_t seed);
  uint64_t Next();
  double Uniform();                     // [0, 1)
  double Uniform(double lo, double hi);  // [lo, hi)
  double Normal();                       // standard normal (Box-Muller)
  int Below(int n);                      // [0, n)
  // The generator's whole state (a checkpoint resumes the very stream).
  std::array<uint64_t, 4> State() const { return {s_[0], s_[1], s_[2], s_[3]}; }
  void Restore(const std::array<uint64_t, 4>& s) { std::copy(s.begin(), s.end(), s_); }

 private:
  uint64_t s_[4];
};

// Mixes several integers into one seed (for per-epoch, per-model streams that make resuming exact).
uint64_t MixSeed(std::initializer_list<uint64_t> parts);

template <typename T>
void FillUniform(Mat<T>* m, double lo, double hi, Rng* rng) {
  for (Eigen::Index i = 0; i < m->size(); ++i) m->data()[i] = static_cast<T>(rng->Uniform(lo, hi));
}

// Zeroes every tensor in the list: backward passes add into gradients, so this is explicit.
template <typename T>
void ZeroAll(const TensorList<T>& list) {
  for (const auto& t : list) t.tensor->setZero();
}

// A broken invariant of the software itself, never a user's mistake (which throws
// std::runtime_error or std::invalid_argument naming the value): the program exits 3 on it, 2 on
// a user's mistake.
class InternalError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

// Always-on internal invariant check (not for user input, which throws with its values). Throws
// InternalError.
[[noreturn]] void CheckFailed(const char* expr, const char* file, int line, const std::string& msg);
#define BLOCKS_CHECK(cond, msg)                                                   \
  do {                                                                            \
    if (!(cond)) ::blocks::learn::CheckFailed(#cond, __FILE__, __LINE__, (msg));  \
  } while (0)

}  // namespace blocks::learn
