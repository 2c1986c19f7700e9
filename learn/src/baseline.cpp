// The end-to-end network (M2, M2-board, the advice models, auto): its parameters, forward and
// backward passes.
#include "blocks/learn/baseline.h"
#include "blocks/learn/tensor_file.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <stdexcept>

namespace blocks::learn {

template <typename T>
void BaselineParams<T>::Resize(const BaselineConfig& c) {
  embedding.Resize(c.vocab, c.embed);
  lstm.Resize(c.embed, c.hidden);
  block.Resize(c.hidden, c.slots);
  direction.Resize(c.hidden, c.directions);
  offsets.setZero(3, c.directions);
  feature.Resize(c.FeatureDim(), c.board_features);
  query.Resize(c.hidden, c.board_features);
  advice.Resize(c.advice_dim, c.advice_dim > 0 ? c.hidden : 0);
  if (c.PerBlockOffset())
    block_direction.setZero(c.directions, c.board_features);
  else
    block_direction.resize(0, 0);
  if (c.attention)
    attention.setZero(1, c.hidden);
  else
    attention.resize(0, 0);
  if (c.direction_attention)
    direction_attention.setZero(1, c.hidden);
  else
    direction_attention.resize(0, 0);
  aux_query.Resize(c.hidden, c.SourceAux() ? c.board_features : 0);
  const bool rel = c.relation > 0 && c.board_features > 0;
  anchor.Resize(c.hidden, rel ? c.board_features : 0);
  relation.Resize(kRelationInputs, rel ? c.relation : 0);
  relation_query.Resize(c.hidden, rel ? c.relation : 0);
}

template <typename T>
void BaselineParams<T>::Init(const BaselineConfig& c, Rng* rng) {
  if (c.objective == HeadObjective::kReferenceMixture && c.absent_slots != AbsentSlots::kMasked)
    throw std::invalid_argument("the reference mixture needs masked absent slots (a padded slot is no block to choose)");
  if (c.direction_attention && c.advice_dim > 0)
    throw std::invalid_argument("direction attention with an advice input (the advice term is added to one summary only)");
  if (!(c.mixture_sigma > 0 && c.mixture_sigma <= 100))
    throw std::invalid_argument("mixture sigma " + std::to_string(c.mixture_sigma) + " block lengths (in (0, 100])");
  if (c.relation < 0 || c.relation > kMaxModelWidth || (c.relation > 0 && c.board_features < 1))
    throw std::invalid_argument("relation units " + std::to_string(c.relation) + " (0, or 1.." +
                                std::to_string(kMaxModelWidth) + " with board features)");
  Resize(c);
  FillUniform(&embedding.table, -c.embed_init, c.embed_init, rng);
  lstm.InitUniform(rng);
  block.InitUniform(rng);
  direction.InitUniform(rng);
  const double k = 1.0 / std::sqrt(static_cast<double>(c.directions));
  FillUniform(&offsets, -k, k, rng);
  if (c.board_features > 0) {
    feature.InitUniform(rng);
    query.InitUniform(rng);
  }
  if (c.advice_dim > 0) advice.InitUniform(rng);
  if (c.PerBlockOffset()) {
    const double kb = 1.0 / std::sqrt(static_cast<double>(c.board_features));
    FillUniform(&block_direction, -kb, kb, rng);
  }
  const double ka = 1.0 / std::sqrt(static_cast<double>(c.hidden));
  if (c.attention) FillUniform(&attention, -ka, ka, rng);
  if (c.direction_attention) FillUniform(&direction_attention, -ka, ka, rng);
  if (c.SourceAux()) aux_query.InitUniform(rng);
  if (relation.w.size() > 0) {
    anchor.InitUniform(rng);
    relation.InitUniform(rng);
    relation_query.InitUniform(rng);
  }
}

template <typename T>
TensorList<T> BaselineParams<T>::List() {
  TensorList<T> list;
  embedding.Append("embedding", &list);
  lstm.Append("lstm", &list);
  block.Append("block", &list);
  direction.Append("direction", &list);
  list.push_back({"offsets", &offsets});
  feature.Append("feature", &list);
  query.Append("query", &list);
  advice.Append("advice", &list);
  list.push_back({"block_direction", &block_direction});
  list.push_back({"attention", &attention});
  list.push_back({"direction_attention", &direction_attention});
  aux_query.Append("aux_query", &list);
  if (relation.w.size() > 0) {  // only then, so the files of models without it keep their bytes
    anchor.Append("anchor", &list);
    relation.Append("relation", &list);
    relation_query.Append("relation_query", &list);
  }
  return list;
}

namespace {

constexpr double kFeatureSlope = 0.01;  // leaky ReLU of the block embeddings

template <typename T>
void PackBatch(const BaselineBatch<T>& batch, BaselineCache<T>* c) {
  c->lstm.layout = PackSequences(batch.tokens, &c->order, &c->ids);
}

// Word attention: adds each sequence's hidden states weighted by softmax_t(vector . h_t) to
// `summary` (H, B); the weights go to `weights` (1, N).
template <typename T>
void AttentionForward(const Mat<T>& vector, const BaselineBatch<T>& batch, const BaselineCache<T>& c, Mat<T>* weights,
                      Mat<T>* summary) {
  const PackedLayout& layout = c.lstm.layout;
  const Mat<T> scores = vector * c.lstm.h;  // (1, N)
  weights->setZero(1, layout.total);
  for (size_t j = 0; j < c.order.size(); ++j) {
    const int b = c.order[j];
    const int len = static_cast<int>(batch.tokens[static_cast<size_t>(b)].size());
    T top = -std::numeric_limits<T>::infinity(), sum = 0;
    for (int t = 0; t < len; ++t) top = std::max(top, scores(0, layout.Column(t, static_cast<int>(j))));
    for (int t = 0; t < len; ++t) {
      const int col = layout.Column(t, static_cast<int>(j));
      (*weights)(0, col) = std::exp(scores(0, col) - top);
      sum += (*weights)(0, col);
    }
    for (int t = 0; t < len; ++t) {
      const int col = layout.Column(t, static_cast<int>(j));
      (*weights)(0, col) /= sum;
      summary->col(b) += (*weights)(0, col) * c.lstm.h.col(col);
    }
  }
}

// Its backward pass: d(summary) into the words' hidden states `dh` (H, N) and the vector's gradient.
template <typename T>
void AttentionBackward(const Mat<T>& vector, const Mat<T>& weights, const BaselineBatch<T>& batch,
                       const BaselineCache<T>& c, const Mat<T>& dsummary, Mat<T>* dvector, Mat<T>* dh) {
  const PackedLayout& layout = c.lstm.layout;
  for (size_t j = 0; j < c.order.size(); ++j) {
    const int b = c.order[j];
    const int len = static_cast<int>(batch.tokens[static_cast<size_t>(b)].size());
    T dot = 0;
    std::vector<T> da(static_cast<size_t>(len));
    for (int t = 0; t < len; ++t) {
      const int col = layout.Column(t, static_cast<int>(j));
      da[static_cast<size_t>(t)] = dsummary.col(b).dot(c.lstm.h.col(col));
      dot += weights(0, col) * da[static_cast<size_t>(t)];
    }
    for (int t = 0; t < len; ++t) {
      const int col = layout.Column(t, static_cast<int>(j));
      const T a = weights(0, col);
      const T ds = a * (da[static_cast<size_t>(t)] - dot);
      dvector->noalias() += ds * c.lstm.h.col(col).transpose();
      dh->col(col) += a * dsummary.col(b) + ds * vector.row(0).transpose();
    }
  }
}

// The summaries after the LSTM: c.last (the last hidden state, + word attention) and, with
// direction_attention, c.direction_last.
template <typename T>
void Summaries(const BaselineConfig& config, const BaselineParams<T>& params, const BaselineBatch<T>& batch,
               BaselineCache<T>* c) {
  if (config.direction_attention) c->direction_last = c->last;
  if (config.attention) AttentionForward(params.attention, batch, *c, &c->attention, &c->last);
  if (config.direction_attention)
    AttentionForward(params.direction_attention, batch, *c, &c->direction_weights, &c->direction_last);
}

// The direction head's input: its own dropped summary with direction_attention, else the shared one.
template <typename T>
const Mat<T>& DirectionInput(const BaselineConfig& config, const BaselineCache<T>& c) {
  return config.direction_attention ? c.direction_dropped : c.dropped;
}

// The readout loss's smoothed distance in block lengths, sqrt(|d|^2 / side^2 + eps^2), of d (3) m.
template <typename T, typename V>
T ReadoutDistance(const V& d) {
  const T side = static_cast<T>(kBlockSide), eps = static_cast<T>(kReadoutLossEps);
  return std::sqrt(d.squaredNorm() / (side * side) + eps * eps);
}

// The reference mixture (HeadObjective::kReferenceMixture), after the block and direction softmaxes.
template <typename T>
T MixtureForward(const BaselineConfig& config, const BaselineParams<T>& params, const BaselineBatch<T>& batch,
                 BaselineCache<T>* cache) {
  BaselineCache<T>& c = *cache;
  const int nb = batch.size();
  const int S = config.slots;
  c.proposals = batch.world;  // (3, S*B)
  if (config.PerBlockOffset()) {
    c.block_dir_logits.noalias() = params.block_direction * c.feat;  // (D, S*B)
    for (int b = 0; b < nb; ++b) c.block_dir_logits.middleCols(static_cast<Eigen::Index>(b) * S, S).colwise() += c.dir_logits.col(b);
    SoftmaxForward(c.block_dir_logits, static_cast<const Mat<T>*>(nullptr), &c.block_dir_probs);
    c.proposals.noalias() += params.offsets * c.block_dir_probs;
  } else if (config.offset) {
    const Mat<T> offset = params.offsets * c.dir_probs;  // (3, B)
    for (int b = 0; b < nb; ++b) c.proposals.middleCols(static_cast<Eigen::Index>(b) * S, S).colwise() += offset.col(b);
  }
  const T inv2s2 = T(1) / (T(2) * static_cast<T>(config.mixture_sigma * kBlockSide * config.mixture_sigma * kBlockSide));
  c.prediction.resize(3, nb);
  c.responsibilities.setZero(S, nb);
  c.chosen.assign(static_cast<size_t>(nb), 0);
  T loss = 0;
  for (int b = 0; b < nb; ++b) {
    // loss_b = logsumexp_k(logit_k) - logsumexp_k(logit_k - |proposal_k - gold|^2 / (2 sigma^2)), real blocks only.
    T max_l = -std::numeric_limits<T>::infinity(), max_a = max_l;
    Eigen::Matrix<T, Eigen::Dynamic, 1> a(S);
    int best = -1;
    for (int k = 0; k < S; ++k) {
      if (batch.slot_mask(k, b) == T(0)) continue;
      const T l = c.block_logits(k, b);
      a(k) = l - (c.proposals.col(static_cast<Eigen::Index>(b) * S + k) - batch.gold.col(b)).squaredNorm() * inv2s2;
      if (best < 0 || l > max_l) {
        max_l = l;
        best = k;
      }
      max_a = std::max(max_a, a(k));
    }
    BLOCKS_CHECK(best >= 0, "an example without blocks");
    T sum_l = 0, sum_a = 0;
    for (int k = 0; k < S; ++k) {
      if (batch.slot_mask(k, b) == T(0)) continue;
      sum_l += std::exp(c.block_logits(k, b) - max_l);
      const T e = std::exp(a(k) - max_a);
      c.responsibilities(k, b) = e;
      sum_a += e;
    }
    c.responsibilities.col(b) /= sum_a;
    loss += (max_l + std::log(sum_l)) - (max_a + std::log(sum_a));
    c.chosen[static_cast<size_t>(b)] = best;
    if (config.readout == MixtureReadout::kMode)
      c.prediction.col(b) = c.proposals.col(static_cast<Eigen::Index>(b) * S + best);
    else
      c.prediction.col(b).noalias() = c.proposals.middleCols(static_cast<Eigen::Index>(b) * S, S) * c.block_probs.col(b);
    if (config.readout_loss > 0) loss += static_cast<T>(config.readout_loss) * ReadoutDistance<T>(c.prediction.col(b) - batch.gold.col(b));
  }
  return loss / static_cast<T>(nb);
}

// SourceAux: source_aux times the mean cross-entropy of the moved block under a softmax over the
// blocks with the second query; 0 (and nothing cached) without it or without the batch's labels.
template <typename T>
T SourceAuxForward(const BaselineConfig& config, const BaselineParams<T>& params, const BaselineBatch<T>& batch,
                   BaselineCache<T>* cache) {
  BaselineCache<T>& c = *cache;
  if (!config.SourceAux() || batch.source_slot.empty()) {
    c.aux_probs.resize(0, 0);
    return T(0);
  }
  const int nb = batch.size(), S = config.slots;
  BLOCKS_CHECK(static_cast<int>(batch.source_slot.size()) == nb, "a moved-block slot per example");
  LinearForward(params.aux_query, c.dropped, &c.aux_query);
  Mat<T> logits(S, nb);
  for (int b = 0; b < nb; ++b)
    logits.col(b).noalias() = c.feat.middleCols(static_cast<Eigen::Index>(b) * S, S).transpose() * c.aux_query.col(b);
  SoftmaxForward(logits, &batch.slot_mask, &c.aux_probs);
  T loss = 0;
  for (int b = 0; b < nb; ++b) {
    const int k = batch.source_slot[static_cast<size_t>(b)];
    BLOCKS_CHECK(k >= 0 && k < S && batch.slot_mask(k, b) != T(0), "the moved block's slot holds no block");
    loss -= std::log(std::max(c.aux_probs(k, b), std::numeric_limits<T>::min()));
  }
  return static_cast<T>(config.source_aux) * loss / static_cast<T>(nb);
}

// The pairs' displacement features (kRelationInputs, S*S*B); see kRelationInputs.
template <typename T>
void RelationInputs(const BaselineBatch<T>& batch, int S, Mat<T>* in) {
  const int nb = batch.size();
  in->resize(kRelationInputs, static_cast<Eigen::Index>(S) * S * nb);
  const T inv_side = T(1) / static_cast<T>(kBlockSide);
  for (int b = 0; b < nb; ++b)
    for (int k = 0; k < S; ++k)
      for (int j = 0; j < S; ++j) {
        const auto col = (static_cast<Eigen::Index>(b) * S + k) * S + j;
        const Eigen::Matrix<T, 3, 1> d =
            (batch.world.col(static_cast<Eigen::Index>(b) * S + k) - batch.world.col(static_cast<Eigen::Index>(b) * S + j)) * inv_side;
        auto g = in->col(col);
        g(0) = d(0) / T(5);
        g(1) = d(2) / T(5);
        g(2) = d(1) / T(2);
        g(3) = std::abs(d(0)) / T(5);
        g(4) = std::abs(d(2)) / T(5);
        g(5) = std::exp(-(d(0) * d(0) + d(2) * d(2)) / T(2));
        g(6) = k == j ? T(1) : T(0);
      }
}

// The second hop (BaselineConfig::relation): adds rel_query(h) . sum_j a_j phi_kj to c.block_logits.
template <typename T>
void RelationForward(const BaselineConfig& config, const BaselineParams<T>& params, const BaselineBatch<T>& batch,
                     BaselineCache<T>* cache) {
  BaselineCache<T>& c = *cache;
  const int nb = batch.size(), S = config.slots;
  RelationInputs(batch, S, &c.rel_in);
  LinearForward(params.relation, c.rel_in, &c.rel_pre);
  LeakyReluForward(c.rel_pre, kFeatureSlope, &c.rel_phi);
  LinearForward(params.anchor, c.dropped, &c.anchor_query);
  Mat<T> anchor_logits(S, nb);
  for (int b = 0; b < nb; ++b)
    anchor_logits.col(b).noalias() = c.feat.middleCols(static_cast<Eigen::Index>(b) * S, S).transpose() * c.anchor_query.col(b);
  SoftmaxForward(anchor_logits, &batch.slot_mask, &c.anchor_probs);
  LinearForward(params.relation_query, c.dropped, &c.rel_query);
  c.rel_feat.resize(config.relation, static_cast<Eigen::Index>(S) * nb);
  for (int b = 0; b < nb; ++b) {
    for (int k = 0; k < S; ++k) {
      const auto bk = static_cast<Eigen::Index>(b) * S + k;
      c.rel_feat.col(bk).noalias() = c.rel_phi.middleCols(bk * S, S) * c.anchor_probs.col(b);
    }
    c.block_logits.col(b).noalias() += c.rel_feat.middleCols(static_cast<Eigen::Index>(b) * S, S).transpose() * c.rel_query.col(b);
  }
}

// Its backward pass from the block logits' gradient: into the block embeddings (dfeat), the
// dropped summary (ddropped) and the three layers.
template <typename T>
void RelationBackward(const BaselineConfig& config, const BaselineParams<T>& params, const BaselineBatch<T>& batch,
                      const BaselineCache<T>& c, const Mat<T>& dblock_logits, BaselineParams<T>* grads, Mat<T>* dfeat,
                      Mat<T>* ddropped) {
  const int nb = batch.size(), S = config.slots, Q = config.relation;
  Mat<T> drel_query(Q, nb);
  Mat<T> drel_feat(Q, static_cast<Eigen::Index>(S) * nb);
  for (int b = 0; b < nb; ++b) {
    const auto cols = static_cast<Eigen::Index>(b) * S;
    drel_query.col(b).noalias() = c.rel_feat.middleCols(cols, S) * dblock_logits.col(b);
    drel_feat.middleCols(cols, S).noalias() = c.rel_query.col(b) * dblock_logits.col(b).transpose();
  }
  LinearBackward(params.relation_query, c.dropped, drel_query, &grads->relation_query, ddropped);
  Mat<T> dphi(Q, static_cast<Eigen::Index>(S) * S * nb);
  Mat<T> danchor_probs = Mat<T>::Zero(S, nb);
  for (int b = 0; b < nb; ++b)
    for (int k = 0; k < S; ++k) {
      const auto bk = static_cast<Eigen::Index>(b) * S + k;
      dphi.middleCols(bk * S, S).noalias() = drel_feat.col(bk) * c.anchor_probs.col(b).transpose();
      danchor_probs.col(b).noalias() += c.rel_phi.middleCols(bk * S, S).transpose() * drel_feat.col(bk);
    }
  Mat<T> drel_pre = Mat<T>::Zero(dphi.rows(), dphi.cols());
  LeakyReluBackward(c.rel_pre, dphi, kFeatureSlope, &drel_pre);
  LinearBackward(params.relation, c.rel_in, drel_pre, &grads->relation, static_cast<Mat<T>*>(nullptr));
  Mat<T> danchor_logits = Mat<T>::Zero(S, nb);
  SoftmaxBackward(c.anchor_probs, danchor_probs, &danchor_logits);
  Mat<T> danchor_query(config.board_features, nb);
  for (int b = 0; b < nb; ++b) {
    const auto cols = static_cast<Eigen::Index>(b) * S;
    danchor_query.col(b).noalias() = c.feat.middleCols(cols, S) * danchor_logits.col(b);
    dfeat->middleCols(cols, S).noalias() += c.anchor_query.col(b) * danchor_logits.col(b).transpose();
  }
  LinearBackward(params.anchor, c.dropped, danchor_query, &grads->anchor, ddropped);
}

// Everything after the LSTM's last hidden state (c.last): advice, dropout, the two softmax heads, the loss.
template <typename T>
T HeadsForward(const BaselineConfig& config, const BaselineParams<T>& params, const BaselineBatch<T>& batch,
               const Mat<T>* dropout_mask, BaselineCache<T>* cache) {
  BaselineCache<T>& c = *cache;
  const int nb = batch.size();
  if (config.advice_dim > 0 && !batch.has_advice.empty()) {
    BLOCKS_CHECK(batch.advice.rows() == config.advice_dim && batch.advice.cols() == nb, "advice features shape");
    for (int b = 0; b < nb; ++b)
      if (batch.has_advice[static_cast<size_t>(b)])
        c.last.col(b).noalias() += params.advice.w * batch.advice.col(b) + params.advice.b;
  }
  if (dropout_mask != nullptr) {
    c.dropout_mask = *dropout_mask;
    DropoutForward(c.last, c.dropout_mask, &c.dropped);
    if (config.direction_attention) DropoutForward(c.direction_last, c.dropout_mask, &c.direction_dropped);
  } else {
    c.dropout_mask.resize(0, 0);
    c.dropped = c.last;
    if (config.direction_attention) c.direction_dropped = c.direction_last;
  }
  if (config.board_features > 0) {
    LinearForward(params.feature, batch.features, &c.feat_pre);
    LeakyReluForward(c.feat_pre, kFeatureSlope, &c.feat);
    LinearForward(params.query, c.dropped, &c.query);
    c.block_logits.resize(config.slots, nb);
    for (int b = 0; b < nb; ++b)
      c.block_logits.col(b).noalias() =
          c.feat.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots).transpose() * c.query.col(b);
    if (config.relation > 0) RelationForward(config, params, batch, &c);
  } else {
    LinearForward(params.block, c.dropped, &c.block_logits);
  }
  SoftmaxForward(c.block_logits, &batch.slot_mask, &c.block_probs);
  LinearForward(params.direction, DirectionInput(config, c), &c.dir_logits);
  SoftmaxForward(c.dir_logits, static_cast<const Mat<T>*>(nullptr), &c.dir_probs);
  const T aux = SourceAuxForward(config, params, batch, &c);
  if (config.objective == HeadObjective::kReferenceMixture) return MixtureForward(config, params, batch, &c) + aux;
  c.prediction.noalias() = params.offsets * c.dir_probs;
  for (int b = 0; b < nb; ++b)
    c.prediction.col(b).noalias() +=
        batch.world.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots) * c.block_probs.col(b);
  return static_cast<T>(config.loss_scale) * (c.prediction - batch.gold).colwise().squaredNorm().sum() / static_cast<T>(nb) + aux;
}

// The reference mixture's backward pass down to the block logits, the direction head's dropped
// summary and, with per-block offsets, the block embeddings.
template <typename T>
void MixtureBackward(const BaselineConfig& config, const BaselineParams<T>& params, const BaselineBatch<T>& batch,
                     const BaselineCache<T>& c, BaselineParams<T>* grads, const Mat<T>* dprediction,
                     Mat<T>* dblock_logits, Mat<T>* ddirection_dropped, Mat<T>* dfeat) {
  const int nb = batch.size();
  const int S = config.slots;
  const auto SB = static_cast<Eigen::Index>(S) * nb;
  Mat<T> dprop = Mat<T>::Zero(3, SB);  // (3, S*B)
  // The gradient reaching the prediction: the caller's, or the readout loss's own.
  Mat<T> dreadout;
  if (dprediction == nullptr && config.readout_loss > 0) {
    const T side2 = static_cast<T>(kBlockSide * kBlockSide);
    dreadout.resize(3, nb);
    for (int b = 0; b < nb; ++b) {
      const auto d = c.prediction.col(b) - batch.gold.col(b);
      dreadout.col(b) = (static_cast<T>(config.readout_loss) / (static_cast<T>(nb) * side2 * ReadoutDistance<T>(d))) * d;
    }
  }
  const Mat<T>* dpred = dprediction != nullptr ? dprediction : (dreadout.size() > 0 ? &dreadout : nullptr);
  if (dpred != nullptr && config.readout == MixtureReadout::kMode) {
    for (int b = 0; b < nb; ++b) dprop.col(static_cast<Eigen::Index>(b) * S + c.chosen[static_cast<size_t>(b)]) += dpred->col(b);
  } else if (dpred != nullptr) {  // kMean: prediction_b = proposals_b * p_b
    Mat<T> dprobs(S, nb);
    for (int b = 0; b < nb; ++b) {
      dprop.middleCols(static_cast<Eigen::Index>(b) * S, S).noalias() = dpred->col(b) * c.block_probs.col(b).transpose();
      dprobs.col(b).noalias() = c.proposals.middleCols(static_cast<Eigen::Index>(b) * S, S).transpose() * dpred->col(b);
    }
    SoftmaxBackward(c.block_probs, dprobs, dblock_logits);
  }
  if (dprediction == nullptr) {  // the mixture's negative log-likelihood
    const T sigma = static_cast<T>(config.mixture_sigma * kBlockSide);
    const T scale = T(1) / static_cast<T>(nb);
    for (int b = 0; b < nb; ++b)
      for (int k = 0; k < S; ++k) {
        if (batch.slot_mask(k, b) == T(0)) continue;
        const T r = c.responsibilities(k, b);
        (*dblock_logits)(k, b) += scale * (c.block_probs(k, b) - r);
        const auto j = static_cast<Eigen::Index>(b) * S + k;
        dprop.col(j) += (scale * r / (sigma * sigma)) * (c.proposals.col(j) - batch.gold.col(b));
      }
  }
  Mat<T> ddir_logits = Mat<T>::Zero(config.directions, nb);
  if (config.PerBlockOffset()) {
    grads->offsets.noalias() += dprop * c.block_dir_probs.transpose();
    const Mat<T> dbdp = params.offsets.transpose() * dprop;  // (D, S*B)
    Mat<T> dbdl = Mat<T>::Zero(config.directions, SB);
    SoftmaxBackward(c.block_dir_probs, dbdp, &dbdl);
    grads->block_direction.noalias() += dbdl * c.feat.transpose();
    dfeat->noalias() = params.block_direction.transpose() * dbdl;  // (P, S*B)
    for (int b = 0; b < nb; ++b) ddir_logits.col(b) = dbdl.middleCols(static_cast<Eigen::Index>(b) * S, S).rowwise().sum();
  } else if (config.offset) {
    Mat<T> doffset(3, nb);
    for (int b = 0; b < nb; ++b) doffset.col(b) = dprop.middleCols(static_cast<Eigen::Index>(b) * S, S).rowwise().sum();
    grads->offsets.noalias() += doffset * c.dir_probs.transpose();
    const Mat<T> ddir_probs = params.offsets.transpose() * doffset;
    SoftmaxBackward(c.dir_probs, ddir_probs, &ddir_logits);
  }
  LinearBackward(params.direction, DirectionInput(config, c), ddir_logits,
                 &grads->direction, ddirection_dropped);
}

}  // namespace

template <typename T>
T BaselineForward(const BaselineConfig& config, const BaselineParams<T>& params,
                  const BaselineBatch<T>& batch, const std::type_identity_t<Mat<T>>* dropout_mask,
                  BaselineCache<T>* cache) {
  PackBatch(batch, cache);
  EmbeddingForward(params.embedding, cache->ids, &cache->x);
  LstmForward(params.lstm, cache->x, cache->lstm.layout, &cache->lstm);
  GatherLastHidden(cache->lstm, cache->order, batch.tokens, &cache->last);
  Summaries(config, params, batch, cache);
  return HeadsForward(config, params, batch, dropout_mask, cache);
}

void BaselineForwardTabulated(const BaselineConfig& config, const BaselineParams<float>& params,
                              const MatF& word_gates, const BaselineBatch<float>& batch,
                              BaselineCache<float>* cache, LstmEngine* engine) {
  if (engine != nullptr && batch.size() == 1 && !config.UsesWordStates()) {  // the engine keeps only the last state
    cache->last = engine->LastHidden(batch.tokens[0]);
    HeadsForward(config, params, batch, static_cast<const MatF*>(nullptr), cache);
    return;
  }
  PackBatch(batch, cache);
  MatF gates(word_gates.rows(), static_cast<Eigen::Index>(cache->ids.size()));
  for (size_t i = 0; i < cache->ids.size(); ++i) gates.col(static_cast<Eigen::Index>(i)) = word_gates.col(cache->ids[i]);
  const PackedLayout layout = cache->lstm.layout;
  LstmForwardProjected(params.lstm, std::move(gates), layout, &cache->lstm);
  GatherLastHidden(cache->lstm, cache->order, batch.tokens, &cache->last);
  Summaries(config, params, batch, cache);
  HeadsForward(config, params, batch, static_cast<const MatF*>(nullptr), cache);
}

template <typename T>
void BaselineBackward(const BaselineConfig& config, const BaselineParams<T>& params,
                      const BaselineBatch<T>& batch, const BaselineCache<T>& c,
                      BaselineParams<T>* grads, const std::type_identity_t<Mat<T>>* dprediction) {
  const int nb = batch.size();
  Mat<T> ddropped = Mat<T>::Zero(config.hidden, nb);
  Mat<T> ddirection_dropped = Mat<T>::Zero(config.hidden, config.direction_attention ? nb : 0);
  Mat<T>* ddir_in = config.direction_attention ? &ddirection_dropped : &ddropped;  // the direction head's input
  Mat<T> dblock_logits = Mat<T>::Zero(config.slots, nb);
  Mat<T> dfeat;  // (P, slots*B) from the per-block offsets (PerBlockOffset)
  if (config.objective == HeadObjective::kReferenceMixture) {
    MixtureBackward(config, params, batch, c, grads, dprediction, &dblock_logits, ddir_in, &dfeat);
  } else {
    const Mat<T> dpred = dprediction != nullptr ? *dprediction
                                                : Mat<T>((T(2) * static_cast<T>(config.loss_scale) / static_cast<T>(nb)) *
                                                         (c.prediction - batch.gold));
    // Offset branch.
    grads->offsets.noalias() += dpred * c.dir_probs.transpose();
    Mat<T> ddir_probs = params.offsets.transpose() * dpred;
    Mat<T> ddir_logits = Mat<T>::Zero(config.directions, nb);
    SoftmaxBackward(c.dir_probs, ddir_probs, &ddir_logits);
    LinearBackward(params.direction, DirectionInput(config, c), ddir_logits,
                   &grads->direction, ddir_in);
    // Reference branch: ref_b = world_b * p_b.
    Mat<T> dblock_probs(config.slots, nb);
    for (int b = 0; b < nb; ++b)
      dblock_probs.col(b).noalias() =
          batch.world.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots).transpose() * dpred.col(b);
    SoftmaxBackward(c.block_probs, dblock_probs, &dblock_logits);
  }
  if (config.board_features > 0) {
    Mat<T> dquery(config.board_features, nb);
    if (dfeat.size() == 0) dfeat.setZero(config.board_features, static_cast<Eigen::Index>(config.slots) * nb);
    if (config.relation > 0) RelationBackward(config, params, batch, c, dblock_logits, grads, &dfeat, &ddropped);
    for (int b = 0; b < nb; ++b) {
      const auto f = c.feat.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots);
      dquery.col(b).noalias() = f * dblock_logits.col(b);
      dfeat.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots).noalias() +=
          c.query.col(b) * dblock_logits.col(b).transpose();
    }
    if (c.aux_probs.size() > 0 && dprediction == nullptr) {  // the auxiliary loss (a loss term only)
      const T scale = static_cast<T>(config.source_aux) / static_cast<T>(nb);
      Mat<T> daux_query(config.board_features, nb);
      for (int b = 0; b < nb; ++b) {
        Eigen::Matrix<T, Eigen::Dynamic, 1> dlogits = scale * c.aux_probs.col(b);  // (slots): softmax minus one-hot
        dlogits(batch.source_slot[static_cast<size_t>(b)]) -= scale;
        const auto cols = c.feat.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots);
        daux_query.col(b).noalias() = cols * dlogits;
        dfeat.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots).noalias() +=
            c.aux_query.col(b) * dlogits.transpose();
      }
      LinearBackward(params.aux_query, c.dropped, daux_query, &grads->aux_query, &ddropped);
    }
    Mat<T> dfeat_pre = Mat<T>::Zero(dfeat.rows(), dfeat.cols());
    LeakyReluBackward(c.feat_pre, dfeat, kFeatureSlope, &dfeat_pre);
    LinearBackward(params.feature, batch.features, dfeat_pre, &grads->feature, static_cast<Mat<T>*>(nullptr));
    LinearBackward(params.query, c.dropped, dquery, &grads->query, &ddropped);
  } else {
    LinearBackward(params.block, c.dropped, dblock_logits, &grads->block, &ddropped);
  }
  // Back through dropout (one mask serves both summaries).
  const auto undrop = [&](const Mat<T>& d) {
    Mat<T> out = Mat<T>::Zero(config.hidden, nb);
    if (c.dropout_mask.size() > 0)
      DropoutBackward(c.dropout_mask, d, &out);
    else
      out = d;
    return out;
  };
  const Mat<T> dlast = undrop(ddropped);
  if (config.advice_dim > 0 && !batch.has_advice.empty()) {
    for (int b = 0; b < nb; ++b)
      if (batch.has_advice[static_cast<size_t>(b)]) {
        grads->advice.w.noalias() += dlast.col(b) * batch.advice.col(b).transpose();
        grads->advice.b += dlast.col(b);
      }
  }
  Mat<T> dh = Mat<T>::Zero(config.hidden, c.lstm.layout.total);
  ScatterLastHidden(c.lstm, c.order, batch.tokens, dlast, &dh);
  if (config.attention) AttentionBackward(params.attention, c.attention, batch, c, dlast, &grads->attention, &dh);
  if (config.direction_attention) {
    const Mat<T> ddirection_last = undrop(ddirection_dropped);
    ScatterLastHidden(c.lstm, c.order, batch.tokens, ddirection_last, &dh);
    AttentionBackward(params.direction_attention, c.direction_weights, batch, c, ddirection_last,
                      &grads->direction_attention, &dh);
  }
  Mat<T> dx = Mat<T>::Zero(config.embed, c.lstm.layout.total);
  LstmBackward(params.lstm, c.x, c.lstm, dh, &grads->lstm, &dx);
  EmbeddingBackward(c.ids, dx, &grads->embedding);
}

template struct BaselineParams<float>;
template struct BaselineParams<double>;
template float BaselineForward(const BaselineConfig&, const BaselineParams<float>&,
                               const BaselineBatch<float>&, const MatF*, BaselineCache<float>*);
template double BaselineForward(const BaselineConfig&, const BaselineParams<double>&,
                                const BaselineBatch<double>&, const MatD*, BaselineCache<double>*);
template void BaselineBackward(const BaselineConfig&, const BaselineParams<float>&,
                               const BaselineBatch<float>&, const BaselineCache<float>&,
                               BaselineParams<float>*, const MatF*);
template void BaselineBackward(const BaselineConfig&, const BaselineParams<double>&,
                               const BaselineBatch<double>&, const BaselineCache<double>&,
                               BaselineParams<double>*, const MatD*);

}  // namespace blocks::learn
