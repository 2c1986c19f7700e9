// Layers on Eigen. Each layer has a parameter struct (also used, as a separate instance, for its
// gradients), a cache of the activations backward needs, and free Forward/Backward functions.
// Backward *adds* into gradients and input gradients; callers zero them explicitly.
// Matrices are column-major with one column per example (or per time step and example).
// Templates are instantiated for float (training) and double (gradient checks).
#pragma once

#include <vector>

#include "blocks/learn/tensor.h"

namespace blocks::learn {

// ---- Linear: y = W x + b -------------------------------------------------------------------
template <typename T>
struct LinearParams {
  Mat<T> w;  // (out, in)
  Mat<T> b;  // (out, 1)
  void Resize(int in, int out);
  void InitUniform(Rng* rng);  // U(-1/sqrt(in), 1/sqrt(in)), PyTorch's default
  void Append(const std::string& prefix, TensorList<T>* list);
};
template <typename T>
void LinearForward(const LinearParams<T>& p, const Mat<T>& x /*(in,B)*/, Mat<T>* y /*(out,B)*/);
template <typename T>
void LinearBackward(const LinearParams<T>& p, const Mat<T>& x, const Mat<T>& dy,
                    LinearParams<T>* grads, Mat<T>* dx /*nullable*/);

// ---- Embedding ----------------------------------------------------------------------------
template <typename T>
struct EmbeddingParams {
  Mat<T> table;  // (E, V)
  void Resize(int vocab, int dim);
  void Append(const std::string& prefix, TensorList<T>* list);
};
template <typename T>
void EmbeddingForward(const EmbeddingParams<T>& p, const std::vector<int>& ids, Mat<T>* out /*(E,N)*/);
template <typename T>
void EmbeddingBackward(const std::vector<int>& ids, const Mat<T>& dout /*(E,N)*/,
                       EmbeddingParams<T>* grads);

// ---- LSTM (gate order i, f, g, o; zero initial state) ----------------------------------------
template <typename T>
struct LstmParams {
  Mat<T> wx;  // (4H, E)
  Mat<T> wh;  // (4H, H)
  Mat<T> b;   // (4H, 1)
  int hidden() const { return static_cast<int>(wh.cols()); }
  void Resize(int input, int hidden);
  void InitUniform(Rng* rng);  // U(-1/sqrt(H), 1/sqrt(H)), PyTorch's default
  void Append(const std::string& prefix, TensorList<T>* list);
};
// Sequences are packed time-major, like PyTorch's PackedSequence: the batch is sorted by length,
// longest first, and step t holds the batch_sizes[t] sequences still running, in columns
// [offset(t), offset(t) + batch_sizes[t]). No work is spent on padding.
struct PackedLayout {
  std::vector<int> batch_sizes;  // non-increasing, > 0
  std::vector<int> offsets;      // column of step t's first sequence
  int total = 0;                 // columns = number of tokens
  int steps() const { return static_cast<int>(batch_sizes.size()); }
  int Column(int t, int j) const { return offsets[t] + j; }
  // From sequence lengths sorted non-increasingly.
  static PackedLayout FromSortedLengths(const std::vector<int>& lengths);
};

template <typename T>
struct LstmCache {
  PackedLayout layout;
  Mat<T> gates;   // (4H, N) activated gates i, f, g, o
  Mat<T> c;       // (H, N) cell states
  Mat<T> h;       // (H, N) hidden states
  Mat<T> h_prev;  // (H, N) each column's previous hidden state (0 at step 0)
  Mat<T> tanh_c;  // (H, N)
};
// x: (E, N) packed inputs.
template <typename T>
void LstmForward(const LstmParams<T>& p, const Mat<T>& x, const PackedLayout& layout, LstmCache<T>* cache);
// Same, with the input projections wx * x + b already computed into `input_gates` (4H, N); used by
// inference, which tabulates them per vocabulary word. `input_gates` is consumed.
template <typename T>
void LstmForwardProjected(const LstmParams<T>& p, Mat<T>&& input_gates, const PackedLayout& layout,
                          LstmCache<T>* cache);
// Packs word-id sequences (each non-empty) longest first: `order[j]` is the sequence at packed
// position j, `ids` the packed ids (time-major).
PackedLayout PackSequences(const std::vector<std::vector<int>>& sequences, std::vector<int>* order,
                           std::vector<int>* ids);
// The hidden state at each sequence's last word, (H, S) in the original sequence order.
template <typename T>
void GatherLastHidden(const LstmCache<T>& cache, const std::vector<int>& order,
                      const std::vector<std::vector<int>>& sequences, Mat<T>* last);
// Backward of GatherLastHidden: dlast (H, S) into dh (H, N), which must be zeroed by the caller.
template <typename T>
void ScatterLastHidden(const LstmCache<T>& cache, const std::vector<int>& order,
                       const std::vector<std::vector<int>>& sequences, const Mat<T>& dlast, Mat<T>* dh);

// dh: (H, N) upstream gradient on every hidden output. dx nullable.
template <typename T>
void LstmBackward(const LstmParams<T>& p, const Mat<T>& x, const LstmCache<T>& cache,
                  const Mat<T>& dh, LstmParams<T>* grads, Mat<T>* dx);

// ---- Softmax over rows, per column; `mask` (K, B) of 0/1 removes entries (nullable) ----------
template <typename T>
void SoftmaxForward(const Mat<T>& logits, const Mat<T>* mask, Mat<T>* probs);
template <typename T>
void SoftmaxBackward(const Mat<T>& probs, const Mat<T>& dprobs, Mat<T>* dlogits);

// ---- Dropout (inverted: kept units are scaled by 1/(1-p)) -----------------------------------
template <typename T>
Mat<T> SampleDropoutMask(int rows, int cols, double p, Rng* rng);
template <typename T>
void DropoutForward(const Mat<T>& x, const Mat<T>& mask, Mat<T>* y);
template <typename T>
void DropoutBackward(const Mat<T>& mask, const Mat<T>& dy, Mat<T>* dx);

// ---- ReLU / leaky ReLU (slope `alpha` below zero; alpha = 0 is ReLU) -------------------------
template <typename T>
void LeakyReluForward(const Mat<T>& x, double alpha, Mat<T>* y);
template <typename T>
void LeakyReluBackward(const Mat<T>& x, const Mat<T>& dy, double alpha, Mat<T>* dx);

}  // namespace blocks::learn
