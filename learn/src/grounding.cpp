// The grounding network: its parameters, forward and backward passes.
#include "blocks/learn/json_strict.h"
#include "blocks/learn/grounding.h"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <tuple>

#include "blocks/learn/tensor_file.h"
#include "blocks/learn/optim.h"

namespace blocks::learn {

using nlohmann::json;


const char* GroundingKindName(GroundingKind k) { return k == GroundingKind::kRestrictive ? "restrictive" : "corrective"; }
const char* SquareSamplingName(SquareSampling s) { return s == SquareSampling::kBalanced ? "balanced" : "symmetric"; }

template <typename T>
void GroundingParams<T>::Resize(const GroundingConfig& c) {
  embedding.Resize(c.vocab, c.embed);
  number.setZero(c.number_values ? c.embed : 0, c.number_values ? 1 : 0);
  lstm.Resize(c.embed, c.hidden);
  sentence.Resize(c.hidden, c.fc);
  axis_x.Resize(1, c.fc);
  axis_y.Resize(1, c.fc);
  axis_z.Resize(1, c.fc);
  out.Resize(c.fc, c.outputs());
}

template <typename T>
void GroundingParams<T>::Init(const GroundingConfig& c, Rng* rng) {
  Resize(c);
  FillUniform(&embedding.table, -1.0, 1.0, rng);
  if (c.number_values) FillUniform(&number, -1.0, 1.0, rng);  // (drawn after the table: models without it init as before)
  lstm.InitUniform(rng);
  sentence.InitUniform(rng);
  axis_x.InitUniform(rng);
  axis_y.InitUniform(rng);
  axis_z.InitUniform(rng);
  out.InitUniform(rng);
}

template <typename T>
TensorList<T> GroundingParams<T>::List() {
  TensorList<T> l;
  embedding.Append("embedding", &l);
  l.push_back({"embedding.number", &number});  // empty (and absent from files) without number values
  lstm.Append("lstm", &l);
  sentence.Append("sentence", &l);
  axis_x.Append("axis_x", &l);
  axis_y.Append("axis_y", &l);
  axis_z.Append("axis_z", &l);
  out.Append("out", &l);
  return l;
}

template <typename T>
TensorList<T> GroundingParams<T>::LstmList() {
  TensorList<T> l;
  lstm.Append("lstm", &l);
  return l;
}

template <typename T>
void GroundingFeatures(const GroundingConfig& cfg, const GroundingParams<T>& p, const std::vector<std::vector<int>>& tokens,
                       GroundingCache<T>* c) {
  c->lstm.layout = PackSequences(tokens, &c->order, &c->ids);
  EmbeddingForward(p.embedding, c->ids, &c->x);
  if (cfg.number_values) {
    BLOCKS_CHECK(static_cast<int>(cfg.word_value.size()) == cfg.vocab && p.number.rows() == cfg.embed, "number values");
    for (size_t i = 0; i < c->ids.size(); ++i)
      if (const double v = cfg.word_value[static_cast<size_t>(c->ids[i])]; v != 0)
        c->x.col(static_cast<Eigen::Index>(i)) += p.number * static_cast<T>(v);
  }
  const PackedLayout layout = c->lstm.layout;
  LstmForward(p.lstm, c->x, layout, &c->lstm);
  GatherLastHidden(c->lstm, c->order, tokens, &c->last);
  LinearForward(p.sentence, c->last, &c->feat_pre);
  LeakyReluForward(c->feat_pre, 0.0, &c->feat);
}

template <typename T>
T GroundingForward(const GroundingConfig& cfg, const GroundingParams<T>& p, const GroundingBatch<T>& b,
                   GroundingCache<T>* cache) {
  GroundingCache<T>& c = *cache;
  GroundingFeatures(cfg, p, b.tokens, &c);
  const Eigen::Index n = b.points.cols();
  BLOCKS_CHECK(static_cast<Eigen::Index>(b.owner.size()) == n, "grounding batch owner size");
  c.scaled = b.points * static_cast<T>(cfg.coordinate_scale);
  c.sum_pre.resize(cfg.fc, n);
  for (Eigen::Index i = 0; i < n; ++i)
    c.sum_pre.col(i) = c.feat.col(b.owner[static_cast<size_t>(i)]) + p.axis_x.w * c.scaled(0, i) + p.axis_x.b +
                       p.axis_y.w * c.scaled(1, i) + p.axis_y.b + p.axis_z.w * c.scaled(2, i) + p.axis_z.b;
  LeakyReluForward(c.sum_pre, 0.0, &c.sum);
  LinearForward(p.out, c.sum, &c.out);
  T loss = 0;
  if (cfg.kind == GroundingKind::kRestrictive) {
    SoftmaxForward(c.out, static_cast<const Mat<T>*>(nullptr), &c.probs);
    for (Eigen::Index i = 0; i < n; ++i) loss -= std::log(std::max(c.probs(b.label[static_cast<size_t>(i)], i), T(1e-30)));
  } else {
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Vector3d from = b.points.col(i).template cast<double>();
      const Eigen::Vector3d to = c.out.col(i).template cast<double>();
      if (!Follows(static_cast<Direction>(b.label[static_cast<size_t>(i)]), from, to))
        loss += (c.out.col(i) - b.corrective_goal.col(i)).squaredNorm();
    }
  }
  return loss / static_cast<T>(n);
}

template <typename T>
void GroundingBackward(const GroundingConfig& cfg, const GroundingParams<T>& p, const GroundingBatch<T>& b,
                       const GroundingCache<T>& c, GroundingParams<T>* g, const std::type_identity_t<Mat<T>>* dout_in) {
  const Eigen::Index n = b.points.cols();
  Mat<T> dout;
  if (dout_in != nullptr) {
    dout = *dout_in;
  } else if (cfg.kind == GroundingKind::kRestrictive) {
    dout = c.probs / static_cast<T>(n);  // softmax + cross-entropy
    for (Eigen::Index i = 0; i < n; ++i) dout(b.label[static_cast<size_t>(i)], i) -= T(1) / static_cast<T>(n);
  } else {
    dout = Mat<T>::Zero(3, n);
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Vector3d from = b.points.col(i).template cast<double>();
      const Eigen::Vector3d to = c.out.col(i).template cast<double>();
      if (!Follows(static_cast<Direction>(b.label[static_cast<size_t>(i)]), from, to))
        dout.col(i) = (T(2) / static_cast<T>(n)) * (c.out.col(i) - b.corrective_goal.col(i));
    }
  }
  Mat<T> dsum = Mat<T>::Zero(cfg.fc, n);
  LinearBackward(p.out, c.sum, dout, &g->out, &dsum);
  Mat<T> dsum_pre = Mat<T>::Zero(cfg.fc, n);
  LeakyReluBackward(c.sum_pre, dsum, 0.0, &dsum_pre);
  Mat<T> dfeat = Mat<T>::Zero(cfg.fc, static_cast<Eigen::Index>(b.tokens.size()));
  for (Eigen::Index i = 0; i < n; ++i) {
    dfeat.col(b.owner[static_cast<size_t>(i)]) += dsum_pre.col(i);
    g->axis_x.w += dsum_pre.col(i) * c.scaled(0, i);
    g->axis_y.w += dsum_pre.col(i) * c.scaled(1, i);
    g->axis_z.w += dsum_pre.col(i) * c.scaled(2, i);
  }
  const Mat<T> dbias = dsum_pre.rowwise().sum();
  g->axis_x.b += dbias;
  g->axis_y.b += dbias;
  g->axis_z.b += dbias;
  Mat<T> dfeat_pre = Mat<T>::Zero(cfg.fc, dfeat.cols());
  LeakyReluBackward(c.feat_pre, dfeat, 0.0, &dfeat_pre);
  Mat<T> dlast = Mat<T>::Zero(cfg.hidden, dfeat.cols());
  LinearBackward(p.sentence, c.last, dfeat_pre, &g->sentence, &dlast);
  Mat<T> dh = Mat<T>::Zero(cfg.hidden, c.lstm.layout.total);
  ScatterLastHidden(c.lstm, c.order, b.tokens, dlast, &dh);
  Mat<T> dx = Mat<T>::Zero(cfg.embed, c.lstm.layout.total);
  LstmBackward(p.lstm, c.x, c.lstm, dh, &g->lstm, &dx);
  EmbeddingBackward(c.ids, dx, &g->embedding);
  if (cfg.number_values)
    for (size_t i = 0; i < c.ids.size(); ++i)
      if (const double v = cfg.word_value[static_cast<size_t>(c.ids[i])]; v != 0)
        g->number += dx.col(static_cast<Eigen::Index>(i)) * static_cast<T>(v);
}

#define BLOCKS_GROUNDING_INSTANTIATE(T)                                                                        \
  template struct GroundingParams<T>;                                                                          \
  template void GroundingFeatures(const GroundingConfig&, const GroundingParams<T>&, const std::vector<std::vector<int>>&, \
                                  GroundingCache<T>*);                                                         \
  template T GroundingForward(const GroundingConfig&, const GroundingParams<T>&, const GroundingBatch<T>&,     \
                              GroundingCache<T>*);                                                             \
  template void GroundingBackward(const GroundingConfig&, const GroundingParams<T>&, const GroundingBatch<T>&, \
                                  const GroundingCache<T>&, GroundingParams<T>*, const Mat<T>*);
BLOCKS_GROUNDING_INSTANTIATE(float)
BLOCKS_GROUNDING_INSTANTIATE(double)

}  // namespace blocks::learn
