#include "blocks/learn/json_strict.h"
#include "blocks/learn/region_classifier.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <mutex>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>

#include "blocks/learn/model_dir.h"
#include "blocks/learn/tensor_file.h"

namespace blocks::learn {

namespace fs = std::filesystem;
using nlohmann::json;

int QuadrantIndex(RegionName q) {
  if (!IsQuadrant(q)) throw std::invalid_argument(std::string(RegionPhrase(q)) + " is not a quadrant");
  return static_cast<int>(q) - static_cast<int>(RegionName::kUpperLeft);
}

RegionName QuadrantAt(int index) {
  BLOCKS_CHECK(index >= 0 && index < kNumQuadrants, "quadrant index " + std::to_string(index));
  return static_cast<RegionName>(static_cast<int>(RegionName::kUpperLeft) + index);
}

template <typename T>
void RegionClassifierParams<T>::Resize(const RegionClassifierConfig& c) {
  embedding.Resize(c.vocab, c.embed);
  lstm.Resize(c.embed, c.hidden);
  board.Resize(3 * c.slots, c.board);
  out.Resize(c.hidden + c.board, kNumQuadrants);
}

template <typename T>
void RegionClassifierParams<T>::Init(const RegionClassifierConfig& c, Rng* rng) {
  Resize(c);
  FillUniform(&embedding.table, -c.embed_init, c.embed_init, rng);
  lstm.InitUniform(rng);
  board.InitUniform(rng);
  out.InitUniform(rng);
}

template <typename T>
TensorList<T> RegionClassifierParams<T>::List() {
  TensorList<T> l;
  embedding.Append("embedding", &l);
  lstm.Append("lstm", &l);
  board.Append("board", &l);
  out.Append("out", &l);
  return l;
}

template <typename T>
T RegionClassifierForward(const RegionClassifierConfig& cfg, const RegionClassifierParams<T>& p,
                          const RegionClassifierBatch<T>& b, const std::type_identity_t<Mat<T>>* dropout_mask,
                          RegionClassifierCache<T>* cache) {
  RegionClassifierCache<T>& c = *cache;
  const int nb = b.size();
  BLOCKS_CHECK(b.world.rows() == 3 * cfg.slots && b.world.cols() == nb, "region batch world shape");
  c.lstm.layout = PackSequences(b.tokens, &c.order, &c.ids);
  EmbeddingForward(p.embedding, c.ids, &c.x);
  const PackedLayout layout = c.lstm.layout;
  LstmForward(p.lstm, c.x, layout, &c.lstm);
  GatherLastHidden(c.lstm, c.order, b.tokens, &c.last);
  if (dropout_mask != nullptr) {
    c.dropout_mask = *dropout_mask;
    DropoutForward(c.last, c.dropout_mask, &c.dropped);
  } else {
    c.dropout_mask.resize(0, 0);
    c.dropped = c.last;
  }
  LinearForward(p.board, b.world, &c.board_pre);
  LeakyReluForward(c.board_pre, cfg.leaky_slope, &c.board);
  c.joint.resize(cfg.hidden + cfg.board, nb);
  c.joint.topRows(cfg.hidden) = c.dropped;
  c.joint.bottomRows(cfg.board) = c.board;
  LinearForward(p.out, c.joint, &c.logits_pre);
  LeakyReluForward(c.logits_pre, cfg.leaky_slope, &c.logits);
  SoftmaxForward(c.logits, static_cast<const Mat<T>*>(nullptr), &c.probs);
  T loss = 0;
  if (!b.label.empty()) {
    BLOCKS_CHECK(static_cast<int>(b.label.size()) == nb, "one label per example");
    for (int i = 0; i < nb; ++i) loss -= std::log(std::max(c.probs(b.label[static_cast<size_t>(i)], i), T(1e-30)));
  }
  return loss / static_cast<T>(nb);
}

template <typename T>
void RegionClassifierBackward(const RegionClassifierConfig& cfg, const RegionClassifierParams<T>& p,
                              const RegionClassifierBatch<T>& b, const RegionClassifierCache<T>& c,
                              RegionClassifierParams<T>* g, const std::type_identity_t<Mat<T>>* dprobs) {
  const int nb = b.size();
  Mat<T> dlogits = Mat<T>::Zero(kNumQuadrants, nb);
  if (dprobs != nullptr) {
    SoftmaxBackward(c.probs, *dprobs, &dlogits);
  } else {
    dlogits = c.probs / static_cast<T>(nb);  // softmax + cross-entropy
    for (int i = 0; i < nb; ++i) dlogits(b.label[static_cast<size_t>(i)], i) -= T(1) / static_cast<T>(nb);
  }
  Mat<T> dlogits_pre = Mat<T>::Zero(kNumQuadrants, nb);
  LeakyReluBackward(c.logits_pre, dlogits, cfg.leaky_slope, &dlogits_pre);
  Mat<T> djoint = Mat<T>::Zero(cfg.hidden + cfg.board, nb);
  LinearBackward(p.out, c.joint, dlogits_pre, &g->out, &djoint);
  const Mat<T> dboard = djoint.bottomRows(cfg.board);
  Mat<T> dboard_pre = Mat<T>::Zero(cfg.board, nb);
  LeakyReluBackward(c.board_pre, dboard, cfg.leaky_slope, &dboard_pre);
  LinearBackward(p.board, b.world, dboard_pre, &g->board, static_cast<Mat<T>*>(nullptr));
  const Mat<T> ddropped = djoint.topRows(cfg.hidden);
  Mat<T> dlast = Mat<T>::Zero(cfg.hidden, nb);
  if (c.dropout_mask.size() > 0)
    DropoutBackward(c.dropout_mask, ddropped, &dlast);
  else
    dlast = ddropped;
  Mat<T> dh = Mat<T>::Zero(cfg.hidden, c.lstm.layout.total);
  ScatterLastHidden(c.lstm, c.order, b.tokens, dlast, &dh);
  Mat<T> dx = Mat<T>::Zero(cfg.embed, c.lstm.layout.total);
  LstmBackward(p.lstm, c.x, c.lstm, dh, &g->lstm, &dx);
  EmbeddingBackward(c.ids, dx, &g->embedding);
}

#define BLOCKS_REGION_INSTANTIATE(T)                                                                               \
  template struct RegionClassifierParams<T>;                                                                       \
  template T RegionClassifierForward(const RegionClassifierConfig&, const RegionClassifierParams<T>&,              \
                                     const RegionClassifierBatch<T>&, const Mat<T>*, RegionClassifierCache<T>*);   \
  template void RegionClassifierBackward(const RegionClassifierConfig&, const RegionClassifierParams<T>&,          \
                                         const RegionClassifierBatch<T>&, const RegionClassifierCache<T>&,         \
                                         RegionClassifierParams<T>*, const Mat<T>*);
BLOCKS_REGION_INSTANTIATE(float)
BLOCKS_REGION_INSTANTIATE(double)

RegionClassifierBatch<float> MakeRegionBatch(const Vocabulary& vocabulary, const std::vector<const Example*>& examples,
                                             Quantity predicts, int slots) {
  RegionClassifierBatch<float> b;
  const auto nb = static_cast<Eigen::Index>(examples.size());
  b.world = MatF::Zero(3 * slots, nb);
  for (Eigen::Index i = 0; i < nb; ++i) {
    const Example& ex = *examples[static_cast<size_t>(i)];
    auto ids = vocabulary.Encode(Tokenize(ex.instruction));
    if (ids.empty())
      throw std::invalid_argument("empty instruction (task " + ex.task + ", move " + std::to_string(ex.move) + ")");
    b.tokens.push_back(std::move(ids));
    if (ex.world.num_blocks > slots)
      throw std::invalid_argument("world has " + std::to_string(ex.world.num_blocks) + " blocks; model has " +
                                  std::to_string(slots) + " slots");
    for (int k = 0; k < ex.world.num_blocks; ++k) b.world.col(i).segment(3 * k, 3) = ex.world.xyz.col(k).cast<float>();
    b.label.push_back(QuadrantIndex(QuadrantOf(Gold(ex, predicts))));
  }
  return b;
}

std::vector<std::array<double, kNumQuadrants>> QuadrantProbabilities(const RegionClassifierModel& m,
                                                                     const std::vector<const Example*>& examples) {
  std::vector<std::array<double, kNumQuadrants>> out;
  RegionClassifierCache<float> cache;
  constexpr size_t kChunk = 64;
  for (size_t i = 0; i < examples.size(); i += kChunk) {
    const auto first = examples.begin() + static_cast<std::ptrdiff_t>(i);
    const std::vector<const Example*> chunk(first, first + static_cast<std::ptrdiff_t>(std::min(kChunk, examples.size() - i)));
    RegionClassifierBatch<float> b = MakeRegionBatch(m.vocabulary, chunk, m.predicts, m.config.slots);
    b.label.clear();
    RegionClassifierForward(m.config, m.params, b, static_cast<const MatF*>(nullptr), &cache);
    for (Eigen::Index k = 0; k < cache.probs.cols(); ++k) {
      std::array<double, kNumQuadrants> p{};
      for (int q = 0; q < kNumQuadrants; ++q) p[static_cast<size_t>(q)] = cache.probs(q, k);
      out.push_back(p);
    }
  }
  return out;
}

std::vector<std::pair<RegionName, double>> RankedQuadrants(const std::array<double, kNumQuadrants>& probs) {
  std::vector<std::pair<RegionName, double>> r;
  for (int q = 0; q < kNumQuadrants; ++q) r.emplace_back(QuadrantAt(q), probs[static_cast<size_t>(q)]);
  std::stable_sort(r.begin(), r.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  return r;
}

// ---- training -------------------------------------------------------------------------------

namespace {

using Clock = std::chrono::steady_clock;

struct RegionTrainer {
  const RegionTrainConfig& config;
  Quantity predicts;
  RegionClassifierModel model;
  RegionClassifierParams<float> grads;
  AdamState adam;
  std::vector<RegionEpoch> history;
  int best_epoch = 0;
  double best_dev = -1;
  std::vector<RegionClassifierBatch<float>> batches;

  RegionTrainer(const RegionTrainConfig& c, Quantity q, const Vocabulary& vocab, const Split& train)
      : config(c), predicts(q) {
    model.predicts = q;
    model.config = c.model;
    model.config.vocab = vocab.size();
    model.vocabulary = vocab;
    Rng rng(MixSeed({c.seed, Stream(), 0x5E610Bu}));
    model.params.Init(model.config, &rng);
    grads.Resize(model.config);
    adam.Init(model.params.List());
    const size_t n = c.max_train_moves < 0 ? train.moves.size()
                                           : std::min(train.moves.size(), static_cast<size_t>(c.max_train_moves));
    for (size_t m = 0; m < n; ++m) {
      std::vector<const Example*> exs;
      for (int i = train.moves[m].first; i < train.moves[m].second; ++i) exs.push_back(&train.examples[static_cast<size_t>(i)]);
      batches.push_back(MakeRegionBatch(vocab, exs, q, model.config.slots));
    }
  }
  uint64_t Stream() const { return predicts == Quantity::kSource ? 1u : 2u; }

  double RunEpoch(int epoch) {
    Rng rng(MixSeed({config.seed, Stream(), static_cast<uint64_t>(epoch), 0x5E6u}));
    auto params = model.params.List();
    auto glist = grads.List();
    RegionClassifierCache<float> cache;
    double loss = 0;
    for (const auto& b : batches) {
      MatF mask;
      const MatF* mp = nullptr;
      if (model.config.dropout > 0) {
        mask = SampleDropoutMask<float>(model.config.hidden, b.size(), model.config.dropout, &rng);
        mp = &mask;
      }
      ZeroAll(glist);
      loss += RegionClassifierForward(model.config, model.params, b, mp, &cache);
      RegionClassifierBackward(model.config, model.params, b, cache, &grads);
      ClipGlobalNorm(glist, config.clip_norm);
      AdamStep(config.adam, params, glist, &adam);
    }
    return loss / static_cast<double>(batches.size());
  }

  json Identity() const {
    return {{"seed", config.seed},          {"predicts", QuantityName(predicts)}, {"min_word_count", config.min_word_count},
            {"clip_norm", config.clip_norm}, {"lr", config.adam.learning_rate},  {"vocab", model.config.vocab},
            {"embed", model.config.embed},  {"hidden", model.config.hidden},    {"board", model.config.board},
            {"dropout", model.config.dropout}, {"leaky_slope", model.config.leaky_slope},
            {"max_train_moves", config.max_train_moves}};
  }

  static json HistoryJson(const std::vector<RegionEpoch>& h) {
    json a = json::array();
    for (const auto& r : h)
      a.push_back({{"epoch", r.epoch}, {"train_loss", r.train_loss}, {"dev_accuracy", r.dev_accuracy},
                   {"dev_top2", r.dev_top2}, {"seconds", r.seconds}});
    return a;
  }

  void SaveCheckpoint(const fs::path& path) {
    WriteCheckpoint(path, "region-checkpoint", Identity().dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), {HistoryJson(history).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), best_epoch, best_dev, config.epochs},
                    model.vocabulary.words(), model.params.List(), adam);
  }

  bool LoadCheckpoint(const fs::path& path) {
    CheckpointProgress p;
    if (!ReadCheckpoint(path, "region-checkpoint", Identity().dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), model.vocabulary.words(), model.params.List(), &adam, &p))
      return false;
    best_epoch = p.best_epoch;
    best_dev = p.best_dev;
    history.clear();
    for (const auto& r : json::parse(p.history))
      history.push_back({r.at("epoch").get<int>(), r.at("train_loss").get<double>(), r.at("dev_accuracy").get<double>(),
                         r.at("dev_top2").get<double>(), r.at("seconds").get<double>()});
    return true;
  }
};

std::pair<double, double> Accuracy(const RegionClassifierModel& m, const Split& split) {
  std::vector<const Example*> exs;
  for (const auto& ex : split.examples) exs.push_back(&ex);
  const auto probs = QuadrantProbabilities(m, exs);
  int top1 = 0, top2 = 0;
  for (size_t i = 0; i < exs.size(); ++i) {
    const auto ranked = RankedQuadrants(probs[i]);
    const RegionName gold = QuadrantOf(Gold(*exs[i], m.predicts));
    top1 += ranked[0].first == gold;
    top2 += ranked[0].first == gold || ranked[1].first == gold;
  }
  const double n = static_cast<double>(exs.size());
  return {top1 / n, top2 / n};
}

void TrainOneRegion(const RegionTrainConfig& config, Quantity q, const Vocabulary& vocab, const Split& train,
                    const Split& dev, const fs::path& out_dir, const RegionProgressFn& progress, std::mutex* mu,
                    std::vector<RegionEpoch>* history, int* best) {
  RegionTrainer tr(config, q, vocab, train);
  const ModelDir layout(out_dir);
  const fs::path ckpt = layout.RegionCheckpoint(q), best_path = layout.RegionClassifier(q);
  tr.LoadCheckpoint(ckpt);
  const int first = static_cast<int>(tr.history.size()) + 1;
  double spent = 0;
  for (int epoch = first; epoch <= config.epochs; ++epoch) {
    const auto t0 = Clock::now();
    RegionEpoch rec;
    rec.epoch = epoch;
    rec.train_loss = tr.RunEpoch(epoch);
    std::tie(rec.dev_accuracy, rec.dev_top2) = Accuracy(tr.model, dev);
    rec.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    spent += rec.seconds;
    tr.history.push_back(rec);
    if (rec.dev_accuracy > tr.best_dev) {
      tr.best_dev = rec.dev_accuracy;
      tr.best_epoch = epoch;
      tr.model.epoch = epoch;
      tr.model.dev_accuracy = rec.dev_accuracy;
      SaveRegionClassifier(best_path, tr.model);  // the best model first, then the checkpoint naming it
    }
    tr.SaveCheckpoint(ckpt);
    if (progress) {
      std::lock_guard<std::mutex> lock(*mu);
      progress(q, rec, config.epochs, spent / (epoch - first + 1) * (config.epochs - epoch));
    }
  }
  *history = tr.history;
  *best = tr.best_epoch;
}

}  // namespace

RegionTrainResult TrainRegionClassifiers(const RegionTrainConfig& config, const Split& train, const Split& dev,
                                         const fs::path& out_dir, const RegionProgressFn& progress) {
  if (config.epochs < 1) throw std::invalid_argument("--epochs must be at least 1 (got " + std::to_string(config.epochs) + ")");
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (!fs::is_directory(out_dir)) throw std::runtime_error(out_dir.string() + ": cannot create output directory");
  const Vocabulary vocab = BuildVocabulary(train, config.min_word_count);
  RegionTrainResult r;
  std::mutex mu;
  std::exception_ptr errors[2];
  auto run = [&](int i) {
    try {
      const CoreTurn turn(config.cores, kQuantities[i]);
      TrainOneRegion(config, kQuantities[i], vocab, train, dev, out_dir, progress, &mu, &r.history[i], &r.best_epoch[i]);
    } catch (...) {
      errors[i] = std::current_exception();
    }
  };
  if (config.cores != nullptr) config.cores->Expect(2);
  if (config.threads >= 2) {
    std::thread t(run, 1);
    run(0);
    t.join();
  } else {
    run(0);
    run(1);
  }
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
  json log = {{"seed", config.seed}, {"epochs", config.epochs}, {"vocab", vocab.size()}};
  for (int i = 0; i < 2; ++i)
    log[QuantityName(kQuantities[i])] = {{"best_epoch", r.best_epoch[i]}, {"history", RegionTrainer::HistoryJson(r.history[i])}};
  WriteFileAtomic(ModelDir(out_dir).RegionLog(), log.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  return r;
}

std::vector<double> TrainRegionClassifierInMemory(const RegionTrainConfig& config, Quantity q, const Split& train,
                                                  RegionClassifierModel* model) {
  RegionTrainer tr(config, q, BuildVocabulary(train, config.min_word_count), train);
  std::vector<double> losses;
  for (int e = 1; e <= config.epochs; ++e) losses.push_back(tr.RunEpoch(e));
  if (model != nullptr) *model = tr.model;
  return losses;
}

void SaveRegionClassifier(const fs::path& path, const RegionClassifierModel& m) {
  TensorFile f;
  f.kind = "region-classifier";
  const RegionClassifierConfig& c = m.config;
  f.metadata = json{{"predicts", QuantityName(m.predicts)}, {"vocab", c.vocab},       {"embed", c.embed},
                    {"hidden", c.hidden},                   {"slots", c.slots},       {"board", c.board},
                    {"dropout", c.dropout},                 {"leaky_slope", c.leaky_slope}, {"epoch", m.epoch},
                    {"dev_accuracy", m.dev_accuracy}}
                   .dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  f.words = m.vocabulary.words();
  auto p = m.params;
  for (const auto& t : p.List()) f.tensors.push_back({t.name, *t.tensor});
  WriteTensorFile(path, f);
}

RegionClassifierModel LoadRegionClassifier(const fs::path& path) { return RegionClassifierFromFile(ReadTensorFile(path), path); }

RegionClassifierModel RegionClassifierFromFile(const TensorFile& f, const fs::path& path) {
  if (f.kind != "region-classifier") throw std::runtime_error(path.string() + ": holds a '" + f.kind + "', not a region classifier");
  RegionClassifierModel m;
  try {
    const json meta = ParseJsonStrict(f.metadata);  // a key given twice is an error
    m.predicts = ParseQuantity(meta.at("predicts").get<std::string>());
    m.config.vocab = CheckedDimension("vocab", meta.at("vocab").get<int>(), 1, kMaxVocabulary);
    m.config.embed = CheckedDimension("embed", meta.at("embed").get<int>(), 1, kMaxModelWidth);
    m.config.hidden = CheckedDimension("hidden", meta.at("hidden").get<int>(), 1, kMaxModelWidth);
    m.config.slots = CheckedDimension("slots", meta.at("slots").get<int>(), 1, kMaxBlocks);
    m.config.board = CheckedDimension("board", meta.at("board").get<int>(), 1, kMaxModelWidth);
    m.config.dropout = meta.at("dropout").get<double>();
    m.config.leaky_slope = meta.at("leaky_slope").get<double>();
    m.epoch = meta.at("epoch").get<int>();
    m.dev_accuracy = meta.at("dev_accuracy").get<double>();
    m.vocabulary = Vocabulary::FromWords(f.words);
  } catch (const std::exception& e) {
    throw std::runtime_error(path.string() + ": bad metadata: " + e.what());
  }
  if (m.vocabulary.size() != m.config.vocab || m.config.slots < 1 || m.config.slots > kMaxBlocks || m.config.board < 1 ||
      m.config.hidden < 1 || m.config.embed < 1)
    throw std::runtime_error(path.string() + ": inconsistent configuration");
  m.params.Resize(m.config);
  CopyTensors(f, m.params.List(), path);
  return m;
}

}  // namespace blocks::learn
