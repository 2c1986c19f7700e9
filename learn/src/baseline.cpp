#include "blocks/learn/baseline.h"

#include <stdexcept>

namespace blocks::learn {

template <typename T>
void BaselineParams<T>::Resize(const BaselineConfig& c) {
  embedding.Resize(c.vocab, c.embed);
  lstm.Resize(c.embed, c.hidden);
  block.Resize(c.hidden, c.slots);
  direction.Resize(c.hidden, c.directions);
  offsets.setZero(3, c.directions);
  feature.Resize(kBlockFeatureDim, c.board_features);
  query.Resize(c.hidden, c.board_features);
  advice.Resize(c.advice_dim, c.advice_dim > 0 ? c.hidden : 0);
}

template <typename T>
void BaselineParams<T>::Init(const BaselineConfig& c, Rng* rng) {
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
  return list;
}

namespace {

constexpr double kFeatureSlope = 0.01;  // leaky ReLU of the block embeddings

template <typename T>
void PackBatch(const BaselineBatch<T>& batch, BaselineCache<T>* c) {
  c->lstm.layout = PackSequences(batch.tokens, &c->order, &c->ids);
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
  } else {
    c.dropout_mask.resize(0, 0);
    c.dropped = c.last;
  }
  if (config.board_features > 0) {
    LinearForward(params.feature, batch.features, &c.feat_pre);
    LeakyReluForward(c.feat_pre, kFeatureSlope, &c.feat);
    LinearForward(params.query, c.dropped, &c.query);
    c.block_logits.resize(config.slots, nb);
    for (int b = 0; b < nb; ++b)
      c.block_logits.col(b).noalias() =
          c.feat.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots).transpose() * c.query.col(b);
  } else {
    LinearForward(params.block, c.dropped, &c.block_logits);
  }
  SoftmaxForward(c.block_logits, &batch.slot_mask, &c.block_probs);
  LinearForward(params.direction, c.dropped, &c.dir_logits);
  SoftmaxForward(c.dir_logits, static_cast<const Mat<T>*>(nullptr), &c.dir_probs);
  c.prediction.noalias() = params.offsets * c.dir_probs;
  for (int b = 0; b < nb; ++b)
    c.prediction.col(b).noalias() +=
        batch.world.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots) * c.block_probs.col(b);
  return static_cast<T>(config.loss_scale) * (c.prediction - batch.gold).colwise().squaredNorm().sum() / static_cast<T>(nb);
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
  return HeadsForward(config, params, batch, dropout_mask, cache);
}

void BaselineForwardTabulated(const BaselineConfig& config, const BaselineParams<float>& params,
                              const MatF& word_gates, const BaselineBatch<float>& batch,
                              BaselineCache<float>* cache, LstmEngine* engine) {
  if (engine != nullptr && batch.size() == 1) {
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
  HeadsForward(config, params, batch, static_cast<const MatF*>(nullptr), cache);
}

template <typename T>
void BaselineBackward(const BaselineConfig& config, const BaselineParams<T>& params,
                      const BaselineBatch<T>& batch, const BaselineCache<T>& c,
                      BaselineParams<T>* grads, const std::type_identity_t<Mat<T>>* dprediction) {
  const int nb = batch.size();
  Mat<T> dpred = dprediction != nullptr ? *dprediction
                                        : Mat<T>((T(2) * static_cast<T>(config.loss_scale) / static_cast<T>(nb)) *
                                                 (c.prediction - batch.gold));
  // Offset branch.
  grads->offsets.noalias() += dpred * c.dir_probs.transpose();
  Mat<T> ddir_probs = params.offsets.transpose() * dpred;
  Mat<T> ddir_logits = Mat<T>::Zero(config.directions, nb);
  SoftmaxBackward(c.dir_probs, ddir_probs, &ddir_logits);
  Mat<T> ddropped = Mat<T>::Zero(config.hidden, nb);
  LinearBackward(params.direction, c.dropped, ddir_logits, &grads->direction, &ddropped);
  // Reference branch: ref_b = world_b * p_b.
  Mat<T> dblock_probs(config.slots, nb);
  for (int b = 0; b < nb; ++b)
    dblock_probs.col(b).noalias() =
        batch.world.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots).transpose() * dpred.col(b);
  Mat<T> dblock_logits = Mat<T>::Zero(config.slots, nb);
  SoftmaxBackward(c.block_probs, dblock_probs, &dblock_logits);
  if (config.board_features > 0) {
    Mat<T> dquery(config.board_features, nb);
    Mat<T> dfeat(config.board_features, static_cast<Eigen::Index>(config.slots) * nb);
    for (int b = 0; b < nb; ++b) {
      const auto f = c.feat.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots);
      dquery.col(b).noalias() = f * dblock_logits.col(b);
      dfeat.middleCols(static_cast<Eigen::Index>(b) * config.slots, config.slots).noalias() =
          c.query.col(b) * dblock_logits.col(b).transpose();
    }
    Mat<T> dfeat_pre = Mat<T>::Zero(dfeat.rows(), dfeat.cols());
    LeakyReluBackward(c.feat_pre, dfeat, kFeatureSlope, &dfeat_pre);
    LinearBackward(params.feature, batch.features, dfeat_pre, &grads->feature, static_cast<Mat<T>*>(nullptr));
    LinearBackward(params.query, c.dropped, dquery, &grads->query, &ddropped);
  } else {
    LinearBackward(params.block, c.dropped, dblock_logits, &grads->block, &ddropped);
  }
  Mat<T> dlast = Mat<T>::Zero(config.hidden, nb);
  if (c.dropout_mask.size() > 0) {
    DropoutBackward(c.dropout_mask, ddropped, &dlast);
  } else {
    dlast = ddropped;
  }
  if (config.advice_dim > 0 && !batch.has_advice.empty()) {
    for (int b = 0; b < nb; ++b)
      if (batch.has_advice[static_cast<size_t>(b)]) {
        grads->advice.w.noalias() += dlast.col(b) * batch.advice.col(b).transpose();
        grads->advice.b += dlast.col(b);
      }
  }
  Mat<T> dh = Mat<T>::Zero(config.hidden, c.lstm.layout.total);
  ScatterLastHidden(c.lstm, c.order, batch.tokens, dlast, &dh);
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

Eigen::MatrixXf BlockFeatures(const World& w, int slots) {
  Eigen::MatrixXf f = Eigen::MatrixXf::Zero(kBlockFeatureDim, slots);
  const int n = w.num_blocks;
  const double s = kBlockSide;
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d p = w.xyz.col(k);
    int above = 0, stack = 0, left = 0, below_z = 0, row = 0, column = 0;
    for (int j = 0; j < n; ++j) {
      if (j == k) continue;
      const Eigen::Vector3d q = w.xyz.col(j);
      const bool same_xz = std::abs(q.x() - p.x()) < s / 2 && std::abs(q.z() - p.z()) < s / 2;
      if (same_xz) {
        ++stack;
        if (q.y() > p.y()) ++above;
      }
      left += q.x() < p.x();
      below_z += q.z() < p.z();
      row += std::abs(q.z() - p.z()) < s / 2;
      column += std::abs(q.x() - p.x()) < s / 2;
    }
    const double denom = std::max(1, n - 1);
    f(0, k) = static_cast<float>(p.x() / 0.8);
    f(1, k) = static_cast<float>(p.z() / 0.8);
    f(2, k) = static_cast<float>((p.y() - s / 2) / s);
    f(3, k) = above == 0 ? 1.0f : 0.0f;
    f(4, k) = static_cast<float>((stack + 1) / 5.0);
    f(5, k) = static_cast<float>(left / denom);
    f(6, k) = static_cast<float>(below_z / denom);
    f(7, k) = static_cast<float>(row / 10.0);
    f(8, k) = static_cast<float>(column / 10.0);
    f(9, k) = 1.0f;
  }
  return f;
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
  for (const auto p : {AdviceProtocol::kNone, AdviceProtocol::kM4, AdviceProtocol::kM5, AdviceProtocol::kM6})
    if (name == AdviceProtocolName(p)) return p;
  throw std::invalid_argument("advice protocol '" + name + "' (none, M4, M5 or M6)");
}

const char* AbsentSlotsName(AbsentSlots a) {
  return a == AbsentSlots::kMasked ? "masked" : "bisk_padding";
}

AbsentSlots ParseAbsentSlots(const std::string& name) {
  for (const auto a : {AbsentSlots::kMasked, AbsentSlots::kBiskPadding})
    if (name == AbsentSlotsName(a)) return a;
  throw std::invalid_argument("absent slots '" + name + "' (masked or bisk_padding)");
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
  batch.features.resize(kBlockFeatureDim, slots * nb);
  for (Eigen::Index b = 0; b < nb; ++b) {
    const Example& ex = *examples[b];
    auto ids = vocabulary.Encode(Tokenize(ex.instruction));
    if (ids.empty())
      throw std::invalid_argument("empty instruction (task " + ex.task + ", move " + std::to_string(ex.move) + ")");
    batch.tokens.push_back(std::move(ids));
    if (ex.world.num_blocks < 1 || ex.world.num_blocks > slots)
      throw std::invalid_argument("world has " + std::to_string(ex.world.num_blocks) + " blocks; model has " +
                                  std::to_string(slots) + " slots");
    for (int k = 0; k < ex.world.num_blocks; ++k) {
      batch.world.col(b * slots + k) = ex.world.xyz.col(k).cast<float>();
      batch.slot_mask(k, b) = 1.0f;
    }
    batch.gold.col(b) = Gold(ex, predicts).cast<float>();
    batch.features.middleCols(b * slots, slots) = BlockFeatures(ex.world, slots);
  }
  return batch;
}

BaselinePredictor::BaselinePredictor(const BaselineModel& model, int threads) : model_(model), threads_(threads) {
  if (threads < 1) throw std::invalid_argument("predictor threads " + std::to_string(threads) + " (>= 1 expected)");
  word_gates_.noalias() = model.params.lstm.wx * model.params.embedding.table;
  word_gates_.colwise() += model.params.lstm.b.col(0);
}

BaselinePredictor::~BaselinePredictor() = default;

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
  out->resize(3, static_cast<Eigen::Index>(examples.size()));
  BaselineCache<float> cache;
  constexpr size_t kChunk = 64;
  for (size_t i = 0; i < examples.size(); i += kChunk) {
    const auto first = examples.begin() + static_cast<std::ptrdiff_t>(i);
    const std::vector<const Example*> chunk(first, first + static_cast<std::ptrdiff_t>(std::min(kChunk, examples.size() - i)));
    auto batch = MakeBatch(model_.vocabulary, chunk, model_.predicts, model_.config);
    if (decorate) decorate(&batch, i);
    BaselineForwardTabulated(model_.config, model_.params, word_gates_, batch, &cache,
                             chunk.size() == 1 ? Engine() : nullptr);
    out->middleCols(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(chunk.size())) = cache.prediction.cast<double>();
    if (breakdowns != nullptr)
      for (Eigen::Index b = 0; b < static_cast<Eigen::Index>(chunk.size()); ++b)
        breakdowns->push_back({cache.prediction.col(b).cast<double>(), cache.block_probs.col(b).cast<double>(),
                               (model_.params.offsets * cache.dir_probs.col(b)).cast<double>()});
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
