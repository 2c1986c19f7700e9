#include "blocks/learn/layers.h"

#include <algorithm>
#include <cmath>

#include "activations.h"
#include "packed_gemm.h"

namespace blocks::learn {

// ---- Linear ---------------------------------------------------------------------------------
template <typename T>
void LinearParams<T>::Resize(int in, int out) {
  w.setZero(out, in);
  b.setZero(out, 1);
}
template <typename T>
void LinearParams<T>::InitUniform(Rng* rng) {
  const double k = 1.0 / std::sqrt(static_cast<double>(w.cols()));
  FillUniform(&w, -k, k, rng);
  FillUniform(&b, -k, k, rng);
}
template <typename T>
void LinearParams<T>::Append(const std::string& prefix, TensorList<T>* list) {
  list->push_back({prefix + ".w", &w});
  list->push_back({prefix + ".b", &b});
}

template <typename T>
void LinearForward(const LinearParams<T>& p, const Mat<T>& x, Mat<T>* y) {
  BLOCKS_CHECK(x.rows() == p.w.cols(), "linear input rows " + std::to_string(x.rows()));
  y->noalias() = p.w * x;
  y->colwise() += p.b.col(0);
}
template <typename T>
void LinearBackward(const LinearParams<T>& p, const Mat<T>& x, const Mat<T>& dy,
                    LinearParams<T>* grads, Mat<T>* dx) {
  grads->w.noalias() += dy * x.transpose();
  grads->b += dy.rowwise().sum();
  if (dx != nullptr) dx->noalias() += p.w.transpose() * dy;
}

// ---- Embedding ------------------------------------------------------------------------------
template <typename T>
void EmbeddingParams<T>::Resize(int vocab, int dim) {
  table.setZero(dim, vocab);
}
template <typename T>
void EmbeddingParams<T>::Append(const std::string& prefix, TensorList<T>* list) {
  list->push_back({prefix + ".table", &table});
}
template <typename T>
void EmbeddingForward(const EmbeddingParams<T>& p, const std::vector<int>& ids, Mat<T>* out) {
  out->resize(p.table.rows(), static_cast<Eigen::Index>(ids.size()));
  for (size_t i = 0; i < ids.size(); ++i) {
    BLOCKS_CHECK(ids[i] >= 0 && ids[i] < p.table.cols(), "word id " + std::to_string(ids[i]));
    out->col(static_cast<Eigen::Index>(i)) = p.table.col(ids[i]);
  }
}
template <typename T>
void EmbeddingBackward(const std::vector<int>& ids, const Mat<T>& dout, EmbeddingParams<T>* grads) {
  for (size_t i = 0; i < ids.size(); ++i)
    grads->table.col(ids[i]) += dout.col(static_cast<Eigen::Index>(i));
}

// ---- LSTM -----------------------------------------------------------------------------------
template <typename T>
void LstmParams<T>::Resize(int input, int hidden_size) {
  wx.setZero(4 * hidden_size, input);
  wh.setZero(4 * hidden_size, hidden_size);
  b.setZero(4 * hidden_size, 1);
}
template <typename T>
void LstmParams<T>::InitUniform(Rng* rng) {
  const double k = 1.0 / std::sqrt(static_cast<double>(hidden()));
  FillUniform(&wx, -k, k, rng);
  FillUniform(&wh, -k, k, rng);
  FillUniform(&b, -k, k, rng);
}
template <typename T>
void LstmParams<T>::Append(const std::string& prefix, TensorList<T>* list) {
  list->push_back({prefix + ".wx", &wx});
  list->push_back({prefix + ".wh", &wh});
  list->push_back({prefix + ".b", &b});
}

PackedLayout PackedLayout::FromSortedLengths(const std::vector<int>& lengths) {
  PackedLayout l;
  BLOCKS_CHECK(!lengths.empty(), "no sequences");
  for (size_t j = 0; j < lengths.size(); ++j) {
    BLOCKS_CHECK(lengths[j] > 0, "empty sequence");
    BLOCKS_CHECK(j == 0 || lengths[j] <= lengths[j - 1], "lengths must be sorted, longest first");
  }
  for (int t = 0; t < lengths[0]; ++t) {
    int n = 0;
    while (n < static_cast<int>(lengths.size()) && lengths[n] > t) ++n;
    l.offsets.push_back(l.total);
    l.batch_sizes.push_back(n);
    l.total += n;
  }
  return l;
}

PackedLayout PackSequences(const std::vector<std::vector<int>>& seqs, std::vector<int>* order, std::vector<int>* ids) {
  const int n = static_cast<int>(seqs.size());
  BLOCKS_CHECK(n > 0, "no sequences to pack");
  order->resize(static_cast<size_t>(n));
  for (int b = 0; b < n; ++b) {
    BLOCKS_CHECK(!seqs[static_cast<size_t>(b)].empty(), "empty token sequence");
    (*order)[static_cast<size_t>(b)] = b;
  }
  std::stable_sort(order->begin(), order->end(), [&](int a, int b) {
    return seqs[static_cast<size_t>(a)].size() > seqs[static_cast<size_t>(b)].size();
  });
  std::vector<int> lengths;
  for (int j : *order) lengths.push_back(static_cast<int>(seqs[static_cast<size_t>(j)].size()));
  PackedLayout l = PackedLayout::FromSortedLengths(lengths);
  ids->resize(static_cast<size_t>(l.total));
  for (int t = 0; t < l.steps(); ++t)
    for (int j = 0; j < l.batch_sizes[static_cast<size_t>(t)]; ++j)
      (*ids)[static_cast<size_t>(l.Column(t, j))] = seqs[static_cast<size_t>((*order)[static_cast<size_t>(j)])][static_cast<size_t>(t)];
  return l;
}

template <typename T>
void GatherLastHidden(const LstmCache<T>& c, const std::vector<int>& order, const std::vector<std::vector<int>>& seqs,
                      Mat<T>* last) {
  last->resize(c.h.rows(), static_cast<Eigen::Index>(seqs.size()));
  for (size_t j = 0; j < order.size(); ++j) {
    const int b = order[j];
    last->col(b) = c.h.col(c.layout.Column(static_cast<int>(seqs[static_cast<size_t>(b)].size()) - 1, static_cast<int>(j)));
  }
}

template <typename T>
void ScatterLastHidden(const LstmCache<T>& c, const std::vector<int>& order, const std::vector<std::vector<int>>& seqs,
                       const Mat<T>& dlast, Mat<T>* dh) {
  for (size_t j = 0; j < order.size(); ++j) {
    const int b = order[j];
    dh->col(c.layout.Column(static_cast<int>(seqs[static_cast<size_t>(b)].size()) - 1, static_cast<int>(j))) += dlast.col(b);
  }
}


template <typename T>
void LstmForwardProjected(const LstmParams<T>& p, Mat<T>&& input_gates, const PackedLayout& layout,
                          LstmCache<T>* cache) {
  const int hs = p.hidden();
  BLOCKS_CHECK(input_gates.rows() == 4 * hs && input_gates.cols() == layout.total, "LSTM input gate shape");
  LstmCache<T>& c = *cache;
  c.layout = layout;
  c.gates = std::move(input_gates);
  c.c.resize(hs, layout.total);
  c.h.resize(hs, layout.total);
  c.h_prev.resize(hs, layout.total);
  c.tanh_c.resize(hs, layout.total);
  PackedLhs<T> wh(p.wh);  // (4H, H), packed once for every step
  for (int t = 0; t < layout.steps(); ++t) {
    const int off = layout.offsets[t];
    const int n = layout.batch_sizes[t];
    auto g = c.gates.middleCols(off, n);
    auto hp = c.h_prev.middleCols(off, n);
    if (t == 0) {
      hp.setZero();
    } else {
      hp = c.h.middleCols(layout.offsets[t - 1], n);
      wh.AddProduct(hp, g);
    }
    SigmoidInPlace(g.topRows(2 * hs));  // i, f
    g.middleRows(2 * hs, hs) = g.middleRows(2 * hs, hs).array().tanh().matrix();
    SigmoidInPlace(g.bottomRows(hs));  // o
    auto cc = c.c.middleCols(off, n);
    if (t == 0) {
      cc = g.topRows(hs).cwiseProduct(g.middleRows(2 * hs, hs));
    } else {
      cc = g.middleRows(hs, hs).cwiseProduct(c.c.middleCols(layout.offsets[t - 1], n)) +
           g.topRows(hs).cwiseProduct(g.middleRows(2 * hs, hs));
    }
    auto tc = c.tanh_c.middleCols(off, n);
    tc = cc.array().tanh().matrix();
    c.h.middleCols(off, n) = g.bottomRows(hs).cwiseProduct(tc);
  }
}

template <typename T>
void LstmForward(const LstmParams<T>& p, const Mat<T>& x, const PackedLayout& layout, LstmCache<T>* cache) {
  BLOCKS_CHECK(x.rows() == p.wx.cols(), "LSTM input rows " + std::to_string(x.rows()));
  BLOCKS_CHECK(x.cols() == layout.total, "LSTM input columns vs layout");
  // Input projections of all steps in one GEMM; only the recurrent part is per step.
  Mat<T> input_gates(p.wx.rows(), x.cols());
  input_gates.noalias() = p.wx * x;
  input_gates.colwise() += p.b.col(0);
  LstmForwardProjected(p, std::move(input_gates), layout, cache);
}

template <typename T>
void LstmBackward(const LstmParams<T>& p, const Mat<T>& x, const LstmCache<T>& c, const Mat<T>& dh,
                  LstmParams<T>* grads, Mat<T>* dx) {
  const int hs = p.hidden();
  const PackedLayout& l = c.layout;
  BLOCKS_CHECK(dh.rows() == hs && dh.cols() == l.total, "LSTM upstream gradient shape");
  const int nmax = l.batch_sizes[0];
  Mat<T> dgates(4 * hs, l.total);  // pre-activation gradients
  // Running gradients into step t's h and c from step t+1; sequences that end at step t start
  // from zero, which holds because a column only becomes active when moving to earlier steps.
  Mat<T> dh_next = Mat<T>::Zero(hs, nmax);
  Mat<T> dc_next = Mat<T>::Zero(hs, nmax);
  Mat<T> dhv(hs, nmax), dcv(hs, nmax);
  PackedLhs<T> wh_t(p.wh, /*transposed=*/true);  // (H, 4H), packed once for every step
  for (int t = l.steps() - 1; t >= 0; --t) {
    const int off = l.offsets[t];
    const int n = l.batch_sizes[t];
    const auto g = c.gates.middleCols(off, n);
    const auto tc = c.tanh_c.middleCols(off, n).array();
    const auto ig = g.topRows(hs).array(), fg = g.middleRows(hs, hs).array();
    const auto gg = g.middleRows(2 * hs, hs).array(), og = g.bottomRows(hs).array();
    auto dg = dgates.middleCols(off, n);
    auto dh_t = dhv.leftCols(n).array();
    auto dc_t = dcv.leftCols(n).array();
    dh_t = dh.middleCols(off, n).array() + dh_next.leftCols(n).array();
    dc_t = dc_next.leftCols(n).array() + dh_t * og * (T(1) - tc * tc);
    dg.topRows(hs).array() = dc_t * gg * ig * (T(1) - ig);
    if (t > 0) {
      dg.middleRows(hs, hs).array() = dc_t * c.c.middleCols(l.offsets[t - 1], n).array() * fg * (T(1) - fg);
    } else {
      dg.middleRows(hs, hs).setZero();  // c_{-1} = 0
    }
    dg.middleRows(2 * hs, hs).array() = dc_t * ig * (T(1) - gg * gg);
    dg.bottomRows(hs).array() = dh_t * tc * og * (T(1) - og);
    dc_next.leftCols(n).array() = dc_t * fg;
    if (t > 0) {
      dh_next.leftCols(n).setZero();
      wh_t.AddProduct(dg, dh_next.leftCols(n));
    }
  }
  // Weight gradients of all steps in one GEMM each (h_prev is 0 at step 0).
  grads->wh.noalias() += dgates * c.h_prev.transpose();
  grads->wx.noalias() += dgates * x.transpose();
  grads->b += dgates.rowwise().sum();
  if (dx != nullptr) dx->noalias() += p.wx.transpose() * dgates;
}

// ---- Softmax --------------------------------------------------------------------------------
template <typename T>
void SoftmaxForward(const Mat<T>& logits, const Mat<T>* mask, Mat<T>* probs) {
  probs->resize(logits.rows(), logits.cols());
  for (Eigen::Index b = 0; b < logits.cols(); ++b) {
    T mx = -std::numeric_limits<T>::infinity();
    for (Eigen::Index k = 0; k < logits.rows(); ++k)
      if (mask == nullptr || (*mask)(k, b) != T(0)) mx = std::max(mx, logits(k, b));
    BLOCKS_CHECK(std::isfinite(static_cast<double>(mx)), "softmax over an empty mask or non-finite logits");
    T sum = 0;
    for (Eigen::Index k = 0; k < logits.rows(); ++k) {
      const T e = (mask == nullptr || (*mask)(k, b) != T(0)) ? std::exp(logits(k, b) - mx) : T(0);
      (*probs)(k, b) = e;
      sum += e;
    }
    probs->col(b) /= sum;
  }
}
template <typename T>
void SoftmaxBackward(const Mat<T>& probs, const Mat<T>& dprobs, Mat<T>* dlogits) {
  for (Eigen::Index b = 0; b < probs.cols(); ++b) {
    const T dot = probs.col(b).dot(dprobs.col(b));
    dlogits->col(b).array() += probs.col(b).array() * (dprobs.col(b).array() - dot);
  }
}

// ---- Dropout --------------------------------------------------------------------------------
template <typename T>
Mat<T> SampleDropoutMask(int rows, int cols, double p, Rng* rng) {
  Mat<T> m(rows, cols);
  const T keep = p < 1.0 ? static_cast<T>(1.0 / (1.0 - p)) : T(0);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = rng->Uniform() < p ? T(0) : keep;
  return m;
}
template <typename T>
void DropoutForward(const Mat<T>& x, const Mat<T>& mask, Mat<T>* y) {
  *y = x.cwiseProduct(mask);
}
template <typename T>
void DropoutBackward(const Mat<T>& mask, const Mat<T>& dy, Mat<T>* dx) {
  *dx += dy.cwiseProduct(mask);
}

// ---- (Leaky) ReLU ---------------------------------------------------------------------------
template <typename T>
void LeakyReluForward(const Mat<T>& x, double alpha, Mat<T>* y) {
  const T a = static_cast<T>(alpha);
  *y = x.unaryExpr([a](T v) { return v > T(0) ? v : a * v; });
}
template <typename T>
void LeakyReluBackward(const Mat<T>& x, const Mat<T>& dy, double alpha, Mat<T>* dx) {
  const T a = static_cast<T>(alpha);
  *dx += x.binaryExpr(dy, [a](T v, T d) { return v > T(0) ? d : a * d; });
}

#define BLOCKS_INSTANTIATE(T)                                                                     \
  template struct LinearParams<T>;                                                                \
  template void LinearForward(const LinearParams<T>&, const Mat<T>&, Mat<T>*);                    \
  template void LinearBackward(const LinearParams<T>&, const Mat<T>&, const Mat<T>&,              \
                               LinearParams<T>*, Mat<T>*);                                        \
  template struct EmbeddingParams<T>;                                                             \
  template void EmbeddingForward(const EmbeddingParams<T>&, const std::vector<int>&, Mat<T>*);    \
  template void EmbeddingBackward(const std::vector<int>&, const Mat<T>&, EmbeddingParams<T>*);   \
  template struct LstmParams<T>;                                                                  \
  template void LstmForward(const LstmParams<T>&, const Mat<T>&, const PackedLayout&, LstmCache<T>*); \
  template void LstmForwardProjected(const LstmParams<T>&, Mat<T>&&, const PackedLayout&, LstmCache<T>*); \
  template void LstmBackward(const LstmParams<T>&, const Mat<T>&, const LstmCache<T>&,            \
                             const Mat<T>&, LstmParams<T>*, Mat<T>*);                             \
  template void GatherLastHidden(const LstmCache<T>&, const std::vector<int>&,                    \
                                 const std::vector<std::vector<int>>&, Mat<T>*);                  \
  template void ScatterLastHidden(const LstmCache<T>&, const std::vector<int>&,                   \
                                  const std::vector<std::vector<int>>&, const Mat<T>&, Mat<T>*);  \
  template void SoftmaxForward(const Mat<T>&, const Mat<T>*, Mat<T>*);                            \
  template void SoftmaxBackward(const Mat<T>&, const Mat<T>&, Mat<T>*);                           \
  template Mat<T> SampleDropoutMask<T>(int, int, double, Rng*);                                   \
  template void DropoutForward(const Mat<T>&, const Mat<T>&, Mat<T>*);                            \
  template void DropoutBackward(const Mat<T>&, const Mat<T>&, Mat<T>*);                           \
  template void LeakyReluForward(const Mat<T>&, double, Mat<T>*);                                 \
  template void LeakyReluBackward(const Mat<T>&, const Mat<T>&, double, Mat<T>*);

BLOCKS_INSTANTIATE(float)
BLOCKS_INSTANTIATE(double)

}  // namespace blocks::learn
