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

namespace {

// Groups sorted coordinates into lines (rows or columns): values within half a block of the
// line's first member share it. Returns each block's line index and the number of lines.
std::vector<int> Lines(const std::vector<double>& v, int* count) {
  const int n = static_cast<int>(v.size());
  std::vector<int> order(static_cast<size_t>(n)), line(static_cast<size_t>(n), 0);
  for (int k = 0; k < n; ++k) order[static_cast<size_t>(k)] = k;
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return v[static_cast<size_t>(a)] < v[static_cast<size_t>(b)]; });
  int current = -1;
  double start = 0.0;
  for (int k : order) {
    const double x = v[static_cast<size_t>(k)];
    if (current < 0 || x - start >= kBlockSide / 2) {
      ++current;
      start = x;
    }
    line[static_cast<size_t>(k)] = current;
  }
  *count = current + 1;
  return line;
}

// Rows of BlockFeatures that MakeBatch also reads or writes, and the length its x, z and distances
// are measured in.
constexpr int kFeatureX = 0, kFeatureZ = 1, kFeatureTop = 3, kFeatureConstant = 9;
constexpr double kFeatureLength = 0.8;  // m: about the board's half width
}  // namespace

Eigen::MatrixXf BlockFeatures(const World& w, int slots, BlockFeatureSet set) {
  Eigen::MatrixXf f = Eigen::MatrixXf::Zero(BlockFeatureDim(set), slots);
  const int n = w.num_blocks;
  const double s = kBlockSide;
  // Two blocks share a stack when they are within half a block in both x and z.
  auto same_stack = [&](int a, int b) {
    return std::abs(w.xyz(0, a) - w.xyz(0, b)) < s / 2 && std::abs(w.xyz(2, a) - w.xyz(2, b)) < s / 2;
  };
  std::vector<int> stack_of(static_cast<size_t>(n));
  int tallest = 0;
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d p = w.xyz.col(k);
    int above = 0, stack = 0, left = 0, below_z = 0, row = 0, column = 0;
    for (int j = 0; j < n; ++j) {
      if (j == k) continue;
      const Eigen::Vector3d q = w.xyz.col(j);
      if (same_stack(j, k)) {
        ++stack;
        if (q.y() > p.y()) ++above;
      }
      left += q.x() < p.x();
      below_z += q.z() < p.z();
      row += std::abs(q.z() - p.z()) < s / 2;
      column += std::abs(q.x() - p.x()) < s / 2;
    }
    const double denom = std::max(1, n - 1);
    f(kFeatureX, k) = static_cast<float>(p.x() / kFeatureLength);
    f(kFeatureZ, k) = static_cast<float>(p.z() / kFeatureLength);
    f(2, k) = static_cast<float>((p.y() - s / 2) / s);
    f(kFeatureTop, k) = above == 0 ? 1.0f : 0.0f;
    f(4, k) = static_cast<float>((stack + 1) / 5.0);
    f(5, k) = static_cast<float>(left / denom);
    f(6, k) = static_cast<float>(below_z / denom);
    f(7, k) = static_cast<float>(row / 10.0);
    f(8, k) = static_cast<float>(column / 10.0);
    f(kFeatureConstant, k) = 1.0f;
    stack_of[static_cast<size_t>(k)] = stack + 1;
    tallest = std::max(tallest, stack + 1);
  }
  if (set == BlockFeatureSet::kBasic || n == 0) return f;
  // Relational features. Rows are lines of equal z, columns lines of equal x (stacks share both).
  std::vector<double> xs(static_cast<size_t>(n)), zs(static_cast<size_t>(n));
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (int k = 0; k < n; ++k) {
    xs[static_cast<size_t>(k)] = w.xyz(0, k);
    zs[static_cast<size_t>(k)] = w.xyz(2, k);
    centroid += w.xyz.col(k);
  }
  centroid /= n;
  int rows = 0, columns = 0;
  const std::vector<int> row_of = Lines(zs, &rows), column_of = Lines(xs, &columns);
  auto rank = [](int i, int count) { return count > 1 ? static_cast<float>(i) / static_cast<float>(count - 1) : 0.5f; };
  // Each stack counts once along a row or column: through its first block.
  std::vector<int> first_of_stack(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) {
    first_of_stack[static_cast<size_t>(k)] = k;
    for (int j = 0; j < k; ++j)
      if (same_stack(j, k)) {
        first_of_stack[static_cast<size_t>(k)] = j;
        break;
      }
  }
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d p = w.xyz.col(k);
    const int r = row_of[static_cast<size_t>(k)], c = column_of[static_cast<size_t>(k)];
    // Place along its row (by x) and its column (by z).
    int row_before = 0, row_after = 0, col_before = 0, col_after = 0;
    // Other stacks below and above it along the diagonals x + z (towards the upper right) and x - z
    // (towards the lower right).
    int below_sum = 0, above_sum = 0, below_diff = 0, above_diff = 0;
    bool touch_left = false, touch_right = false, touch_back = false, touch_front = false;
    double nearest = 10.0;
    for (int j = 0; j < n; ++j) {
      if (j == k) continue;
      const Eigen::Vector3d q = w.xyz.col(j);
      const double dx = q.x() - p.x(), dz = q.z() - p.z();
      const bool other_stack = !same_stack(j, k);
      if (other_stack && first_of_stack[static_cast<size_t>(j)] == j) {  // each other stack once
        if (row_of[static_cast<size_t>(j)] == r) (dx < 0 ? row_before : row_after) += 1;
        if (column_of[static_cast<size_t>(j)] == c) (dz < 0 ? col_before : col_after) += 1;
        (q.x() + q.z() - p.x() - p.z() < 0 ? below_sum : above_sum) += 1;
        (q.x() - q.z() - p.x() + p.z() < 0 ? below_diff : above_diff) += 1;
      }
      // Touching: a neighbour next to it within half a block sideways and at most 1.5 blocks away.
      if (std::abs(dz) < s / 2 && std::abs(dx) >= s / 2 && std::abs(dx) < 1.5 * s) (dx < 0 ? touch_left : touch_right) = true;
      if (std::abs(dx) < s / 2 && std::abs(dz) >= s / 2 && std::abs(dz) < 1.5 * s) (dz < 0 ? touch_back : touch_front) = true;
      if (other_stack) nearest = std::min(nearest, std::hypot(dx, dz));
    }
    const int in_row = row_before + row_after, in_col = col_before + col_after;
    f(10, k) = rank(r, rows);                                   // 0 = bottom row (small z), 1 = top row
    f(11, k) = r == 0 ? 1.0f : 0.0f;                            // in the bottom row
    f(12, k) = r == rows - 1 ? 1.0f : 0.0f;                     // in the top row
    f(13, k) = rank(c, columns);                                // 0 = leftmost column, 1 = rightmost
    f(14, k) = c == 0 ? 1.0f : 0.0f;
    f(15, k) = c == columns - 1 ? 1.0f : 0.0f;
    f(16, k) = in_row > 0 ? static_cast<float>(row_before) / static_cast<float>(in_row) : 0.5f;  // place in its row
    f(17, k) = in_row > 0 && row_before == 0 ? 1.0f : 0.0f;     // first (leftmost) of a row of several
    f(18, k) = in_row > 0 && row_after == 0 ? 1.0f : 0.0f;      // last (rightmost) of a row of several
    f(19, k) = in_col > 0 ? static_cast<float>(col_before) / static_cast<float>(in_col) : 0.5f;  // place in its column
    f(20, k) = in_col > 0 && col_before == 0 ? 1.0f : 0.0f;     // lowest of a column of several
    f(21, k) = in_col > 0 && col_after == 0 ? 1.0f : 0.0f;      // highest of a column of several
    f(22, k) = touch_left ? 1.0f : 0.0f;
    f(23, k) = touch_right ? 1.0f : 0.0f;
    f(24, k) = touch_back ? 1.0f : 0.0f;
    f(25, k) = touch_front ? 1.0f : 0.0f;
    f(26, k) = static_cast<float>(std::hypot(p.x(), p.z()) / kFeatureLength);                              // from the board centre
    f(27, k) = static_cast<float>(std::hypot(p.x() - centroid.x(), p.z() - centroid.z()) / kFeatureLength);  // from the blocks' centre
    f(28, k) = static_cast<float>(std::min(nearest, 1.6) / kFeatureLength);                                   // to its nearest other stack
    f(29, k) = stack_of[static_cast<size_t>(k)] == tallest && tallest > 1 ? 1.0f : 0.0f;            // in the tallest stack
    const float others = static_cast<float>(std::max(1, below_sum + above_sum));
    f(30, k) = static_cast<float>(below_sum) / others;
    f(31, k) = above_sum == 0 ? 1.0f : 0.0f;  // the most upper-right stack
    f(32, k) = below_sum == 0 ? 1.0f : 0.0f;  // the most lower-left
    f(33, k) = static_cast<float>(below_diff) / others;
    f(34, k) = above_diff == 0 ? 1.0f : 0.0f;  // the most lower-right
    f(35, k) = below_diff == 0 ? 1.0f : 0.0f;  // the most upper-left
  }
  return f;
}

namespace {

// The enum value whose name (as written in model files and on the command line) is `name`; throws
// std::invalid_argument naming it and the alternatives ("advice protocol 'x' (none, M4, M5 or M6)").
template <typename E>
E ParseByName(const std::string& name, std::initializer_list<E> values, const char* (*name_of)(E), const char* what) {
  std::string choices;
  size_t i = 0;
  for (const E v : values) {
    if (name == name_of(v)) return v;
    choices += (i == 0 ? "" : i + 1 == values.size() ? " or " : ", ") + std::string(name_of(v));
    ++i;
  }
  throw std::invalid_argument(std::string(what) + " '" + name + "' (" + choices + ")");
}

}  // namespace

const char* HeadObjectiveName(HeadObjective o) {
  return o == HeadObjective::kRegression ? "regression" : "reference_mixture";
}

HeadObjective ParseHeadObjective(const std::string& name) {
  return ParseByName(name, {HeadObjective::kRegression, HeadObjective::kReferenceMixture}, HeadObjectiveName, "head objective");
}

const char* MixtureReadoutName(MixtureReadout r) { return r == MixtureReadout::kMode ? "mode" : "mean"; }

MixtureReadout ParseMixtureReadout(const std::string& name) {
  return ParseByName(name, {MixtureReadout::kMode, MixtureReadout::kMean}, MixtureReadoutName, "mixture readout");
}

const char* EnsembleReadoutName(EnsembleReadout r) { return r == EnsembleReadout::kMedian ? "median" : "mean"; }

EnsembleReadout ParseEnsembleReadout(const std::string& name) {
  return ParseByName(name, {EnsembleReadout::kMedian, EnsembleReadout::kMean}, EnsembleReadoutName, "ensemble readout");
}

Eigen::Vector3d GeometricMedian(const Eigen::Matrix3Xd& points, const Eigen::VectorXd& weights) {
  if (points.cols() != weights.size())
    throw std::invalid_argument("geometric median: " + std::to_string(points.cols()) + " points and " +
                                std::to_string(weights.size()) + " weights");
  std::vector<Eigen::Index> used;
  for (Eigen::Index i = 0; i < weights.size(); ++i) {
    if (!std::isfinite(weights(i)) || weights(i) < 0)
      throw std::invalid_argument("geometric median: weight " + std::to_string(i) + " is " + std::to_string(weights(i)));
    if (weights(i) == 0) continue;
    if (!points.col(i).allFinite()) throw std::invalid_argument("geometric median: point " + std::to_string(i) + " is not finite");
    used.push_back(i);
  }
  if (used.empty()) throw std::invalid_argument("geometric median: no positive weight");
  // Points closer than this are one point (a block's position proposed by several members).
  constexpr double kSame = 1e-12;  // m
  // A data point is the median when the pull of the others, |sum_i w_i (p_i - p_j) / |p_i - p_j||,
  // is at most the weight at it; the objective is not differentiable there, so check these first.
  for (const Eigen::Index j : used) {
    Eigen::Vector3d pull = Eigen::Vector3d::Zero();
    double at = 0;
    for (const Eigen::Index i : used) {
      const Eigen::Vector3d d = points.col(i) - points.col(j);
      const double r = d.norm();
      if (r <= kSame)
        at += weights(i);
      else
        pull += weights(i) * d / r;
    }
    if (pull.norm() <= at) return points.col(j);
  }
  // Otherwise the median lies off every data point, where Weiszfeld's iteration converges.
  double total = 0;
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  for (const Eigen::Index i : used) {
    x += weights(i) * points.col(i);
    total += weights(i);
  }
  x /= total;
  constexpr int kMaxIterations = 10000;
  constexpr double kTolerance = 1e-10;  // m
  for (int it = 0; it < kMaxIterations; ++it) {
    Eigen::Vector3d num = Eigen::Vector3d::Zero();
    double den = 0;
    for (const Eigen::Index i : used) {
      const double w = weights(i) / std::max((points.col(i) - x).norm(), kSame);
      num += w * points.col(i);
      den += w;
    }
    const Eigen::Vector3d next = num / den;
    const double step = (next - x).norm();
    x = next;
    if (step <= kTolerance) break;
  }
  return x;
}

const char* BlockFeatureSetName(BlockFeatureSet s) { return s == BlockFeatureSet::kBasic ? "basic" : "relational"; }

BlockFeatureSet ParseBlockFeatureSet(const std::string& name) {
  return ParseByName(name, {BlockFeatureSet::kBasic, BlockFeatureSet::kRelational}, BlockFeatureSetName, "block features");
}

const char* AdviceProtocolName(AdviceProtocol p) {
  switch (p) {
    case AdviceProtocol::kNone: return "none";
    case AdviceProtocol::kM4: return "M4";
    case AdviceProtocol::kM5: return "M5";
    case AdviceProtocol::kM6: return "M6";
  }
  return "?";
}

AdviceProtocol ParseAdviceProtocol(const std::string& name) {
  return ParseByName(name, {AdviceProtocol::kNone, AdviceProtocol::kM4, AdviceProtocol::kM5, AdviceProtocol::kM6},
                     AdviceProtocolName, "advice protocol");
}

const char* AbsentSlotsName(AbsentSlots a) {
  return a == AbsentSlots::kMasked ? "masked" : "bisk_padding";
}

AbsentSlots ParseAbsentSlots(const std::string& name) {
  return ParseByName(name, {AbsentSlots::kMasked, AbsentSlots::kBiskPadding}, AbsentSlotsName, "absent slots");
}

BaselineBatch<float> MakeBatch(const Vocabulary& vocabulary, const std::vector<const Example*>& examples,
                               Quantity predicts, const BaselineConfig& config) {
  BaselineBatch<float> batch;
  const int slots = config.slots;
  const bool padded = config.absent_slots == AbsentSlots::kBiskPadding;
  const auto nb = static_cast<Eigen::Index>(examples.size());
  if (padded) {
    batch.world.setConstant(3, slots * nb, static_cast<float>(kBiskPaddingCoordinate));
    batch.slot_mask.setOnes(slots, nb);  // no mask: the padding is a point like any other
  } else {
    batch.world.setZero(3, slots * nb);
    batch.slot_mask.setZero(slots, nb);
  }
  batch.gold.resize(3, nb);
  batch.features.setZero(config.FeatureDim(), slots * nb);
  for (Eigen::Index b = 0; b < nb; ++b) {
    const Example& ex = *examples[b];
    auto ids = vocabulary.Encode(Tokenize(ex.instruction));
    if (ids.empty())
      throw std::invalid_argument("empty instruction (task " + ex.task + ", move " + std::to_string(ex.move) + ")");
    batch.tokens.push_back(std::move(ids));
    if (ex.world.num_blocks < 1 || ex.world.num_blocks > slots)
      throw std::invalid_argument("world has " + std::to_string(ex.world.num_blocks) + " blocks; model has " +
                                  std::to_string(slots) + " slots");
    const Eigen::MatrixXf features = BlockFeatures(ex.world, slots, config.features);
    for (int k = 0; k < ex.world.num_blocks; ++k) {
      batch.world.col(b * slots + k) = ex.world.xyz.col(k).cast<float>();
      batch.slot_mask(k, b) = config.liftable_only && features(kFeatureTop, k) == 0.0f ? 0.0f : 1.0f;
    }
    batch.gold.col(b) = Gold(ex, predicts).cast<float>();
    batch.features.middleCols(b * slots, slots).topRows(features.rows()) = features;
    if (config.source_feature || config.SourceAux()) {  // the slot of the block nearest ex.source (a block)
      Eigen::Index k = 0;
      (ex.world.xyz.leftCols(ex.world.num_blocks).colwise() - ex.source).colwise().squaredNorm().minCoeff(&k);
      if (config.source_feature) batch.features(config.SourceFeatureRow(), b * slots + k) = 1.0f;
      if (config.SourceAux()) batch.source_slot.push_back(static_cast<int>(k));
    }
    if (config.landmarks) {
      if (ex.world.num_blocks + kNumLandmarks > slots)
        throw std::invalid_argument("world has " + std::to_string(ex.world.num_blocks) + " blocks; a model with " +
                                    std::to_string(kNumLandmarks) + " landmarks in " + std::to_string(slots) +
                                    " slots takes at most " + std::to_string(slots - kNumLandmarks));
      for (int j = 0; j < kNumLandmarks; ++j) {
        const Eigen::Index col = b * slots + ex.world.num_blocks + j;
        const float x = static_cast<float>(kLandmarkSpan * (j % 3 - 1)), z = static_cast<float>(kLandmarkSpan * (j / 3 - 1));
        batch.world.col(col) << x, static_cast<float>(kBlockSide / 2), z;
        batch.slot_mask(ex.world.num_blocks + j, b) = 1.0f;
        batch.features(kFeatureX, col) = static_cast<float>(x / kFeatureLength);  // the rest stays 0
        batch.features(kFeatureZ, col) = static_cast<float>(z / kFeatureLength);
        batch.features(kFeatureConstant, col) = 1.0f;
        batch.features(config.LandmarkFeatureRow(), col) = 1.0f;
      }
    }
  }
  return batch;
}

namespace {

// The offset part of example b's prediction: of its chosen block for the reference mixture.
Eigen::Vector3d BreakdownOffset(const BaselineConfig& config, const BaselineCache<float>& c, const BaselineBatch<float>& batch,
                                int b, const MatF& offsets) {
  if (config.objective != HeadObjective::kReferenceMixture) return (offsets * c.dir_probs.col(b)).cast<double>();
  if (config.readout == MixtureReadout::kMean) {  // prediction - the reference sum_k p_k w_k
    const auto S = config.slots;
    return (c.prediction.col(b) - batch.world.middleCols(static_cast<Eigen::Index>(b) * S, S) * c.block_probs.col(b)).cast<double>();
  }
  const auto j = static_cast<Eigen::Index>(b) * config.slots + c.chosen[static_cast<size_t>(b)];
  return (c.proposals.col(j) - batch.world.col(j)).cast<double>();
}

}  // namespace

BaselinePredictor::BaselinePredictor(const BaselineModel& model, int threads, const BaselinePredictor* source)
    : model_(model), threads_(threads), source_(source) {
  if (threads < 1) throw std::invalid_argument("predictor threads " + std::to_string(threads) + " (>= 1 expected)");
  if (model.config.source_feature && source == nullptr)
    throw std::invalid_argument("the " + model.name + " " + QuantityName(model.predicts) +
                                " model reads the moved block: it needs its source model's predictor");
  if (source != nullptr && source->model().predicts != Quantity::kSource)
    throw std::invalid_argument("the source predictor given to the " + model.name + " model predicts the " +
                                QuantityName(source->model().predicts));
  word_gates_.noalias() = model.params.lstm.wx * model.params.embedding.table;
  word_gates_.colwise() += model.params.lstm.b.col(0);
}

BaselinePredictor::BaselinePredictor(const std::vector<const BaselineModel*>& members, EnsembleReadout readout, int threads)
    : model_(members.empty() || members[0] == nullptr ? throw std::invalid_argument("an ensemble needs members") : *members[0]),
      threads_(threads),
      ensemble_readout_(readout) {
  if (members.size() < 2) throw std::invalid_argument("an ensemble needs at least 2 members, " + std::to_string(members.size()) + " given");
  for (size_t m = 0; m < members.size(); ++m) {
    if (members[m] == nullptr) throw std::invalid_argument("ensemble member " + std::to_string(m + 1) + " is null");
    const BaselineModel& b = *members[m];
    const std::string who = "ensemble member " + std::to_string(m + 1) + " (" + b.name + " " + QuantityName(b.predicts) + ")";
    if (b.predicts != model_.predicts)
      throw std::invalid_argument(who + " predicts another quantity than member 1 (" + QuantityName(model_.predicts) + ")");
    if (b.config.objective != HeadObjective::kReferenceMixture)
      throw std::invalid_argument(who + " is a " + HeadObjectiveName(b.config.objective) +
                                  " model; an ensemble pools reference mixtures");
    if (b.advice != AdviceProtocol::kNone)
      throw std::invalid_argument(who + " takes " + AdviceProtocolName(b.advice) + " advice; an ensemble's members take none");
    if (b.config.source_feature) throw std::invalid_argument(who + " reads the moved block; an ensemble's members do not");
    // Its two passes' averaged breakdown is not one mixture, so pooling it would not be the member's own prediction.
    if (b.config.mirror_average)
      throw std::invalid_argument(who + " averages itself with its mirror image; an ensemble pools single passes");
    if (b.config.slots != model_.config.slots)
      throw std::invalid_argument(who + " has " + std::to_string(b.config.slots) + " block slots, member 1 " +
                                  std::to_string(model_.config.slots));
    if (b.vocabulary.words() != model_.vocabulary.words())
      throw std::invalid_argument(who + " has another vocabulary than member 1 (" + std::to_string(b.vocabulary.size()) + " and " +
                                  std::to_string(model_.vocabulary.size()) + " words): train the members on the same data");
    members_.push_back(std::make_unique<BaselinePredictor>(b, threads));
  }
}

BaselinePredictor::~BaselinePredictor() = default;

void BaselinePredictor::RunEnsemble(const std::vector<const Example*>& examples, const Decorator& decorate,
                                    Eigen::Matrix3Xd* out, std::vector<Breakdown>* breakdowns) const {
  if (decorate) throw std::invalid_argument("an ensemble's networks take no advice");
  std::vector<std::vector<Breakdown>> parts;
  for (const auto& m : members_) parts.push_back(m->PredictBreakdowns(examples));
  const auto K = static_cast<Eigen::Index>(members_.size());
  const double share = 1.0 / static_cast<double>(K);
  out->resize(3, static_cast<Eigen::Index>(examples.size()));
  for (size_t i = 0; i < examples.size(); ++i) {
    const Eigen::Index S = parts[0][i].block_probs.size();
    Eigen::Matrix3Xd points(3, K * S);
    Eigen::VectorXd weights(K * S);
    Breakdown d;
    d.block_probs = Eigen::VectorXd::Zero(S);
    Eigen::Matrix3Xd weighted = Eigen::Matrix3Xd::Zero(3, S), plain = Eigen::Matrix3Xd::Zero(3, S);
    for (Eigen::Index m = 0; m < K; ++m) {
      const Breakdown& b = parts[static_cast<size_t>(m)][i];
      BLOCKS_CHECK(b.block_probs.size() == S && b.proposals.cols() == S, "ensemble members of one slot count");
      points.middleCols(m * S, S) = b.proposals;
      weights.segment(m * S, S) = share * b.block_probs;
      d.block_probs += share * b.block_probs;
      weighted += share * b.proposals * b.block_probs.asDiagonal();
      plain += share * b.proposals;
    }
    d.proposals.resize(3, S);
    for (Eigen::Index k = 0; k < S; ++k)
      d.proposals.col(k) = d.block_probs(k) > 0 ? Eigen::Vector3d(weighted.col(k) / d.block_probs(k)) : Eigen::Vector3d(plain.col(k));
    d.prediction = ensemble_readout_ == EnsembleReadout::kMedian ? GeometricMedian(points, weights) : Eigen::Vector3d(points * weights);
    Eigen::Index best = 0;
    d.block_probs.maxCoeff(&best);
    d.likeliest = d.proposals.col(best);
    const World& world = examples[i]->world;
    Eigen::Vector3d reference = Eigen::Vector3d::Zero();
    for (int k = 0; k < world.num_blocks && k < S; ++k) reference += d.block_probs(k) * world.xyz.col(k);
    d.offset = d.prediction - reference;
    out->col(static_cast<Eigen::Index>(i)) = d.prediction;
    if (breakdowns != nullptr) breakdowns->push_back(std::move(d));
  }
}

LstmEngine* BaselinePredictor::Engine() const {
  // Built on the first single instruction: batch-only users (eval, simulate) never pay for it.
  std::call_once(engine_once_, [this] { engine_ = std::make_unique<LstmEngine>(model_.params.lstm, word_gates_, threads_); });
  return engine_.get();
}

Eigen::Matrix3Xd BaselinePredictor::Predict(const std::vector<const Example*>& examples, const Decorator& decorate) const {
  Eigen::Matrix3Xd out;
  Run(examples, decorate, &out, nullptr);
  return out;
}

std::vector<BaselinePredictor::Breakdown> BaselinePredictor::PredictBreakdowns(const std::vector<const Example*>& examples,
                                                                             const Decorator& decorate) const {
  Eigen::Matrix3Xd out;
  std::vector<Breakdown> b;
  Run(examples, decorate, &out, &b);
  return b;
}

void BaselinePredictor::Run(const std::vector<const Example*>& examples, const Decorator& decorate,
                            Eigen::Matrix3Xd* out, std::vector<Breakdown>* breakdowns) const {
  if (!members_.empty()) {
    RunEnsemble(examples, decorate, out, breakdowns);
    return;
  }
  if (model_.config.source_feature) {
    // The moved block is the one the source model would grasp, never the gold.
    const std::vector<Breakdown> moved = source_->PredictBreakdowns(examples);
    std::vector<Example> with_source;
    with_source.reserve(examples.size());
    for (size_t i = 0; i < examples.size(); ++i) {
      with_source.push_back(*examples[i]);
      with_source.back().source = moved[i].likeliest.value_or(moved[i].prediction);
    }
    std::vector<const Example*> ptrs;
    for (const Example& ex : with_source) ptrs.push_back(&ex);
    RunAveraged(ptrs, decorate, out, breakdowns);
    return;
  }
  RunAveraged(examples, decorate, out, breakdowns);
}

void BaselinePredictor::RunAveraged(const std::vector<const Example*>& examples, const Decorator& decorate,
                                    Eigen::Matrix3Xd* out, std::vector<Breakdown>* breakdowns) const {
  if (!model_.config.mirror_average) {
    RunOnce(examples, decorate, out, breakdowns);
    return;
  }
  BLOCKS_CHECK(!decorate, "a mirror-averaged readout takes no advice (the advice is not mirrored)");
  std::vector<Example> mirrored;
  mirrored.reserve(examples.size());
  for (const Example* ex : examples) mirrored.push_back(MirrorExample(*ex));
  std::vector<const Example*> mirrored_ptrs;
  for (const Example& ex : mirrored) mirrored_ptrs.push_back(&ex);
  const bool mixture = model_.config.objective == HeadObjective::kReferenceMixture;
  Eigen::Matrix3Xd direct, back;
  std::vector<Breakdown> direct_parts, back_parts;
  const bool parts = breakdowns != nullptr;
  RunOnce(examples, nullptr, &direct, parts ? &direct_parts : nullptr);
  RunOnce(mirrored_ptrs, nullptr, &back, parts ? &back_parts : nullptr);
  const Eigen::Vector3d flip(-1.0, 1.0, 1.0);  // the mirror image's x axis, mapped back
  *out = 0.5 * (direct + flip.asDiagonal() * back);
  if (!parts) return;
  for (size_t i = 0; i < examples.size(); ++i) {
    const Breakdown& a = direct_parts[i];
    const Breakdown& m = back_parts[i];
    Breakdown d;
    d.prediction = out->col(static_cast<Eigen::Index>(i));
    d.block_probs = 0.5 * (a.block_probs + m.block_probs);
    d.offset = 0.5 * (a.offset + flip.cwiseProduct(m.offset));
    if (mixture) {
      Eigen::Index k = 0;
      d.block_probs.maxCoeff(&k);
      d.proposals = 0.5 * (a.proposals + flip.asDiagonal() * m.proposals);
      d.likeliest = d.proposals.col(k);
    }
    breakdowns->push_back(std::move(d));
  }
}

void BaselinePredictor::RunOnce(const std::vector<const Example*>& examples, const Decorator& decorate,
                                Eigen::Matrix3Xd* out, std::vector<Breakdown>* breakdowns) const {
  out->resize(3, static_cast<Eigen::Index>(examples.size()));
  BaselineCache<float> cache;
  constexpr size_t kChunk = 64;
  for (size_t i = 0; i < examples.size(); i += kChunk) {
    const auto first = examples.begin() + static_cast<std::ptrdiff_t>(i);
    const std::vector<const Example*> chunk(first, first + static_cast<std::ptrdiff_t>(std::min(kChunk, examples.size() - i)));
    auto batch = MakeBatch(model_.vocabulary, chunk, model_.predicts, model_.config);
    batch.source_slot.clear();  // the auxiliary loss is training's; a prediction never reads it
    if (decorate) decorate(&batch, i);
    BaselineForwardTabulated(model_.config, model_.params, word_gates_, batch, &cache,
                             chunk.size() == 1 ? Engine() : nullptr);
    out->middleCols(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(chunk.size())) = cache.prediction.cast<double>();
    if (breakdowns != nullptr)
      for (Eigen::Index b = 0; b < static_cast<Eigen::Index>(chunk.size()); ++b) {
        Breakdown d{cache.prediction.col(b).cast<double>(), cache.block_probs.col(b).cast<double>(),
                    BreakdownOffset(model_.config, cache, batch, static_cast<int>(b), model_.params.offsets), std::nullopt, {}};
        if (model_.config.objective == HeadObjective::kReferenceMixture) {
          d.proposals = cache.proposals.middleCols(b * model_.config.slots, model_.config.slots).cast<double>();
          d.likeliest = d.proposals.col(cache.chosen[static_cast<size_t>(b)]);
        }
        breakdowns->push_back(std::move(d));
      }
  }
}

Example ExampleFor(const World& world, const std::string& instruction) {
  if (instruction.find_first_not_of(" \t\r\n") == std::string::npos) throw std::invalid_argument("empty instruction");
  if (instruction.size() > kMaxInstructionChars)
    throw std::invalid_argument("the instruction has " + std::to_string(instruction.size()) + " characters (at most " +
                                std::to_string(kMaxInstructionChars) + ")");
  for (int k = 0; k < world.num_blocks; ++k)
    if (!world.xyz.col(k).allFinite())
      throw std::invalid_argument("block " + std::to_string(k) + " has a non-finite coordinate");
  Example ex;
  ex.world = world;
  ex.instruction = instruction;
  ex.task = "(interactive)";
  ex.source.setZero();
  ex.target.setZero();
  return ex;
}

BaselinePredictor::Breakdown BaselinePredictor::PredictBreakdown(const World& world, const std::string& instruction) const {
  const Example ex = ExampleFor(world, instruction);
  return PredictBreakdowns({&ex})[0];
}

Eigen::Vector3d BaselinePredictor::Predict(const World& world, const std::string& instruction,
                                           const Decorator& decorate) const {
  const Example ex = ExampleFor(world, instruction);
  return Predict(std::vector<const Example*>{&ex}, decorate).col(0);
}

}  // namespace blocks::learn
