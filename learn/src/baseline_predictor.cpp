// Predicting with a trained pair: one model, a mirror-averaged one or an ensemble, read out by
// the mixture's mode, mean or geometric median.
#include "blocks/learn/baseline.h"
#include "blocks/learn/tensor_file.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <stdexcept>

namespace blocks::learn {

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
