#include "blocks/learn/train.h"

#include <chrono>
#include <memory>
#include <mutex>
#include <optional>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>

#include "blocks/learn/json_strict.h"
#include "blocks/learn/metric.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "config_json.h"

namespace blocks::learn {

namespace fs = std::filesystem;
using nlohmann::json;

Split TrainingMoves(const Split& train, const TrainConfig& config) {
  Split split = config.mirror ? WithMirroredMoves(train) : train;
  return config.flip ? WithFlippedMoves(split) : split;
}

namespace {

bool UsesAdviceWords(const TrainConfig& c) { return c.advice != nullptr && c.advice->protocol() == AdviceProtocol::kM4; }

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

struct EncodedMoves {
  std::unique_ptr<const Split> split;  // the moves trained on, which `examples` points into (held, so never dangling)
  std::vector<BaselineBatch<float>> batches;
  std::vector<std::vector<const Example*>> examples;  // per batch
  int total = 0;
};

// The training moves (TrainingMoves) as batches;
// the first TrainConfig::max_train_moves of them when that is set.
EncodedMoves EncodeMoves(const Vocabulary& vocab, const Split& train, Quantity predicts, const BaselineConfig& model,
                         const TrainConfig& config) {
  EncodedMoves e;
  e.split = std::make_unique<const Split>(TrainingMoves(train, config));
  const Split& split = *e.split;
  const int max_moves = config.max_train_moves;
  const size_t n = max_moves < 0 ? split.moves.size() : std::min(split.moves.size(), static_cast<size_t>(max_moves));
  for (size_t m = 0; m < n; ++m) {
    std::vector<const Example*> exs;
    for (int i = split.moves[m].first; i < split.moves[m].second; ++i) exs.push_back(&split.examples[i]);
    e.batches.push_back(MakeBatch(vocab, exs, predicts, model));
    e.examples.push_back(exs);
    e.total += static_cast<int>(exs.size());
  }
  return e;
}

// One model's optimisation state: everything a checkpoint must hold to resume exactly.
struct Trainer {
  const TrainConfig& config;
  Quantity predicts;
  BaselineModel model;
  BaselineParams<float> grads;
  AdamState adam;
  std::vector<EpochRecord> history;
  int best_epoch = 0;
  double best_dev = std::numeric_limits<double>::infinity();

  Trainer(const TrainConfig& c, Quantity p, const Vocabulary& vocab) : config(c), predicts(p) {
    model.name = c.name;
    model.predicts = predicts;
    model.config = c.model;
    if (c.auto_model) {
      MakeAuto(&model.config, p == Quantity::kSource);
      model.config.mixture_sigma = p == Quantity::kSource ? c.source_sigma : c.target_sigma;
      model.config.features = c.auto_features;
      model.config.readout = p == Quantity::kSource ? c.source_readout : c.target_readout;
      model.config.readout_loss = p == Quantity::kSource ? c.source_readout_loss : c.target_readout_loss;
      if (p == Quantity::kTarget && c.target_hidden > 0) model.config.hidden = c.target_hidden;
      model.config.mirror_average = p == Quantity::kSource ? c.source_mirror_average : c.target_mirror_average;
      model.config.source_feature = p == Quantity::kTarget && c.target_source_feature;
      model.config.landmarks = p == Quantity::kTarget && c.target_landmarks;
      model.config.source_aux = p == Quantity::kTarget ? c.target_source_aux : 0.0;
      model.config.relation = p == Quantity::kSource ? c.source_relation : c.target_relation;
    }
    model.config.vocab = vocab.size();
    model.config.advice_dim = c.advice != nullptr ? c.advice->advice_dim() : 0;
    model.vocabulary = vocab;
    if (c.advice != nullptr) {
      model.advice = c.advice->protocol();
      if (c.advice->grounding() != nullptr) model.grounding_fingerprint = GroundingFingerprint(*c.advice->grounding());
    }
    Rng rng(MixSeed({c.seed, Stream(), 0xC0FFEEu}));
    model.params.Init(model.config, &rng);
    if (const BaselineModel* init = c.init[static_cast<int>(p)]; init != nullptr) {
      // The first iteration's parameters; the advice layer is new (initialised above).
      if (init->predicts != p) throw std::invalid_argument("the initial " + std::string(QuantityName(p)) + " model predicts the " + QuantityName(init->predicts));
      if (init->vocabulary.words() != vocab.words())
        throw std::invalid_argument("the initial models' vocabulary differs from this training data's (min count?)");
      BaselineConfig ic = init->config;
      ic.advice_dim = model.config.advice_dim;
      if (ic.embed != model.config.embed || ic.hidden != model.config.hidden || ic.board_features != model.config.board_features)
        throw std::invalid_argument("the initial models have another architecture");
      const LinearParams<float> advice_layer = model.params.advice;
      model.params = init->params;
      model.params.advice = advice_layer;
      init_fingerprint = ModelFingerprint(*init);
    }
    grads.Resize(model.config);
    adam.Init(model.params.List());
    if (Averaging()) average = model.params;
  }
  uint32_t init_fingerprint = 0;
  BaselineParams<float> average;  // the moving average of the parameters (TrainConfig::weight_average)
  BaselineModel scored_;          // the model with the averaged parameters (Scored)

  bool Averaging() const { return config.weight_average > 0; }

  void UpdateAverage() {
    const double t = static_cast<double>(adam.step);
    const float d = static_cast<float>(std::min(config.weight_average, (1.0 + t) / (10.0 + t)));
    const auto avg = average.List();
    const auto now = model.params.List();
    for (size_t i = 0; i < avg.size(); ++i) *avg[i].tensor = d * *avg[i].tensor + (1.0f - d) * *now[i].tensor;
  }

  // What dev evaluates and the model file holds: the trained parameters, or their moving average.
  const BaselineModel& Scored() {
    if (!Averaging()) return model;
    scored_ = model;
    scored_.params = average;
    return scored_;
  }

  // The moving average in a checkpoint, named apart from the parameters.
  TensorList<float> AverageTensors() {
    TensorList<float> out;
    if (!Averaging()) return out;
    for (auto t : average.List()) out.push_back({"average." + t.name, t.tensor});
    return out;
  }

  uint64_t Stream() const { return predicts == Quantity::kSource ? 1u : 2u; }  // per-model random streams

  double RunEpoch(const EncodedMoves& moves, int epoch) {
    const auto& batches = moves.batches;
    // Per-epoch streams make a resumed run identical to an uninterrupted one.
    Rng rng(MixSeed({config.seed, Stream(), static_cast<uint64_t>(epoch)}));
    // Advice: exactly advice_fraction of the examples, chosen afresh each epoch (own stream).
    Rng advice_rng(MixSeed({config.seed, Stream(), static_cast<uint64_t>(epoch), 0xAD71CEu}));
    // M6: the direction from the current model's unadvised prediction towards gold.
    std::vector<Direction> directions;
    std::vector<int> wrong;  // the current prediction lies in the wrong quadrant
    if (config.advice != nullptr && config.advice->protocol() == AdviceProtocol::kM6) {
      std::vector<const Example*> all;
      for (const auto& exs : moves.examples) all.insert(all.end(), exs.begin(), exs.end());
      const Eigen::Matrix3Xd now = BaselinePredictor(model).Predict(all);
      for (size_t i = 0; i < all.size(); ++i) {
        const Eigen::Vector3d p = now.col(static_cast<Eigen::Index>(i));
        directions.push_back(DirectionTowards(p, Gold(*all[i], predicts)));
        wrong.push_back(QuadrantOf(p) != QuadrantOf(Gold(*all[i], predicts)));
      }
    }
    std::vector<int> give;
    if (config.advice != nullptr && config.advise_when_wrong) {
      BLOCKS_CHECK(!wrong.empty(), "advising where wrong needs the current predictions (M6)");
      give = wrong;
    } else if (config.advice != nullptr) {
      give.assign(static_cast<size_t>(moves.total), 0);
      const int k = static_cast<int>(config.advice_fraction * moves.total);
      for (int i = 0; i < k; ++i) give[static_cast<size_t>(i)] = 1;
      for (size_t i = give.size(); i > 1; --i)
        std::swap(give[i - 1], give[static_cast<size_t>(advice_rng.Below(static_cast<int>(i)))]);
    }
    std::vector<size_t> first(batches.size());
    for (size_t i = 0, acc = 0; i < batches.size(); acc += moves.examples[i].size(), ++i) first[i] = acc;
    std::vector<size_t> order(batches.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = i;
    if (config.shuffle)
      for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[static_cast<size_t>(rng.Below(static_cast<int>(i)))]);
    auto params = model.params.List();
    auto glist = grads.List();
    BaselineCache<float> cache;
    double loss_sum = 0.0;
    BaselineBatch<float> advised;
    for (size_t i : order) {
      const BaselineBatch<float>* batch_ptr = &batches[i];
      if (config.advice != nullptr) {
        advised = batches[i];
        const std::vector<int> g(give.begin() + static_cast<std::ptrdiff_t>(first[i]),
                                 give.begin() + static_cast<std::ptrdiff_t>(first[i] + moves.examples[i].size()));
        if (config.centred_squares) {
          std::vector<std::string> sentences(g.size());
          for (size_t k = 0; k < g.size(); ++k) {
            if (!g[k]) continue;
            const Eigen::Vector3d shift(advice_rng.Uniform(-config.square_jitter, config.square_jitter), 0,
                                        advice_rng.Uniform(-config.square_jitter, config.square_jitter));
            const CentredSquare sq = CentredSquare::Around(Gold(*moves.examples[i][k], predicts) + shift,
                                                           config.advice->grounding()->config.square_step_cm);
            sentences[k] = CentredSentence(sq, predicts, SentenceSet::kTrain, &advice_rng);
          }
          config.advice->AddSentences(model.vocabulary, sentences, &advised);
        } else if (directions.empty()) {
          config.advice->AddQuadrantAdvice(model.vocabulary, moves.examples[i], predicts, g, SentenceSet::kTrain,
                                           &advice_rng, &advised);
        } else {
          const std::vector<Direction> d(directions.begin() + static_cast<std::ptrdiff_t>(first[i]),
                                         directions.begin() + static_cast<std::ptrdiff_t>(first[i] + moves.examples[i].size()));
          config.advice->AddCorrectiveAdvice(d, g, SentenceSet::kTrain, &advice_rng, &advised);
        }
        batch_ptr = &advised;
      }
      if (config.word_dropout > 0) {
        if (batch_ptr != &advised) advised = *batch_ptr;
        for (auto& seq : advised.tokens)
          for (int& id : seq)
            if (rng.Uniform() < config.word_dropout) id = Vocabulary::kUnknown;
        batch_ptr = &advised;
      }
      const auto& batch = *batch_ptr;
      const MatF mask = SampleDropoutMask<float>(model.config.hidden, batch.size(), model.config.dropout, &rng);
      ZeroAll(glist);
      loss_sum += BaselineForward(model.config, model.params, batch, &mask, &cache);
      BaselineBackward(model.config, model.params, batch, cache, &grads);
      ClipGlobalNorm(glist, config.clip_norm);
      AdamStep(config.adam, params, glist, &adam);
      if (Averaging()) UpdateAverage();
    }
    return loss_sum / static_cast<double>(batches.size());
  }

  const BaselineModel* source_model = nullptr;  // source_feature: the trained source model dev reads

  ErrorSummary Evaluate(const BaselineModel& m, const Split& split) const {
    if (config.dev_error) return config.dev_error(m, split);
    std::vector<const Example*> exs;
    for (const auto& ex : split.examples) exs.push_back(&ex);
    BLOCKS_CHECK(!m.config.source_feature || source_model != nullptr, "a target model reading the moved block needs the source model");
    std::optional<BaselinePredictor> source;
    if (m.config.source_feature) source.emplace(*source_model);
    const Eigen::Matrix3Xd pred = BaselinePredictor(m, 1, source ? &*source : nullptr).Predict(exs);
    std::vector<double> err;
    for (size_t i = 0; i < exs.size(); ++i)
      err.push_back(BlockDistance(pred.col(static_cast<Eigen::Index>(i)), Gold(*exs[i], predicts)));
    return Summarize(err);
  }

  json Identity() const {
    json id = {{"name", config.name},       {"seed", config.seed},
            {"predicts", QuantityName(predicts)}, {"min_word_count", config.min_word_count},
            {"clip_norm", config.clip_norm}, {"shuffle", config.shuffle},
            {"lr", config.adam.learning_rate}, {"vocab", model.config.vocab},
            {"embed", model.config.embed}, {"hidden", model.config.hidden},
            {"dropout", model.config.dropout}, {"embed_init", model.config.embed_init},
            {"board_features", model.config.board_features},
            {"advice_dim", model.config.advice_dim}, {"advice_fraction", config.advice_fraction},
            {"advice", AdviceProtocolName(model.advice)}, {"grounding_fingerprint", model.grounding_fingerprint},
            {"max_train_moves", config.max_train_moves}};
    if (init_fingerprint != 0) id["init_fingerprint"] = init_fingerprint;  // M6: the first iteration's model
    if (model.config.source_feature) {
      // Dev selects the target reading this source model's prediction: a resumed run must read the same.
      BLOCKS_CHECK(source_model != nullptr, "a target model reading the moved block needs the source model");
      id["source_fingerprint"] = ModelFingerprint(*source_model);
    }
    // Only when not the defaults: checkpoints written before these options stay resumable.
    if (model.config.absent_slots != AbsentSlots::kMasked) id["absent_slots"] = AbsentSlotsName(model.config.absent_slots);
    if (model.config.loss_scale != 1.0) id["loss_scale"] = model.config.loss_scale;
    AddNewerConfigFields(model.config, &id);
    if (config.advise_when_wrong) id["advise_when_wrong"] = true;
    if (config.mirror) id["mirror"] = true;
    if (config.flip) id["flip"] = true;
    if (Averaging()) id["weight_average"] = config.weight_average;
    if (config.word_dropout > 0) id["word_dropout"] = config.word_dropout;
    if (config.centred_squares) {
      id["centred_squares"] = true;
      id["square_jitter"] = config.square_jitter;
    }
    if (config.select_with_follow) {  // absent in older checkpoints
      id["select_with_follow"] = true;
      id["follow_margin"] = config.follow_margin;  // a resumed run must select with the same agent
    }
    return id;
  }

  static json HistoryJson(const std::vector<EpochRecord>& h) {
    json a = json::array();
    for (const auto& r : h)
      a.push_back({{"epoch", r.epoch}, {"train_loss", r.train_loss}, {"dev_mean", r.dev_mean},
                   {"dev_median", r.dev_median}, {"seconds", r.seconds}});
    return a;
  }

  void SaveCheckpoint(const fs::path& path) {
    WriteCheckpoint(path, "baseline-checkpoint", Identity().dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), {HistoryJson(history).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), best_epoch, best_dev, config.epochs},
                    model.vocabulary.words(), model.params.List(), adam, AverageTensors());
  }

  // Returns false when there is no checkpoint; throws when it belongs to another configuration.
  bool LoadCheckpoint(const fs::path& path) {
    CheckpointProgress p;
    if (!ReadCheckpoint(path, "baseline-checkpoint", Identity().dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), model.vocabulary.words(), model.params.List(), &adam, &p,
                        AverageTensors()))
      return false;
    best_epoch = p.best_epoch;
    best_dev = p.best_dev;
    history.clear();
    for (const auto& r : json::parse(p.history))
      history.push_back({r.at("epoch").get<int>(), r.at("train_loss").get<double>(), r.at("dev_mean").get<double>(),
                         r.at("dev_median").get<double>(), r.at("seconds").get<double>()});
    return true;
  }
};

void TrainOne(const TrainConfig& config, Quantity predicts, const Vocabulary& vocab,
              const Split& train, const Split& dev, const fs::path& out_dir, const ProgressFn& progress,
              std::mutex* progress_mutex, std::vector<EpochRecord>* history, int* best_epoch,
              const BaselineModel* source_model = nullptr) {
  Trainer tr(config, predicts, vocab);
  tr.source_model = source_model;
  const auto batches = EncodeMoves(vocab, train, predicts, tr.model.config, config);
  const fs::path ckpt = ModelDir(out_dir).Checkpoint(predicts);
  const fs::path best_path = ModelDir(out_dir).Model(predicts);
  tr.LoadCheckpoint(ckpt);
  const int first = static_cast<int>(tr.history.size()) + 1;
  BaselineModel best = tr.model;
  if (tr.best_epoch > 0) best = LoadBaselineModel(best_path);
  double spent = 0.0;
  for (int epoch = first; epoch <= config.epochs; ++epoch) {
    const auto t0 = Clock::now();
    EpochRecord rec;
    rec.epoch = epoch;
    rec.train_loss = tr.RunEpoch(batches, epoch);
    const ErrorSummary d = tr.Evaluate(tr.Scored(), dev);
    rec.dev_mean = d.mean;
    rec.dev_median = d.median;
    rec.seconds = Seconds(t0, Clock::now());
    spent += rec.seconds;
    tr.history.push_back(rec);
    const bool improved = d.mean < tr.best_dev;
    if (improved) {
      tr.best_dev = d.mean;
      tr.best_epoch = epoch;
      tr.model.epoch = epoch;
      tr.model.dev_mean = d.mean;
      SaveBaselineModel(best_path, tr.Scored());  // best model first, then the checkpoint naming it
    }
    tr.SaveCheckpoint(ckpt);
    if (progress) {
      ProgressEvent ev;
      ev.predicts = predicts;
      ev.record = rec;
      ev.epochs = config.epochs;
      ev.eta_seconds = spent / (epoch - first + 1) * (config.epochs - epoch);
      ev.improved = improved;
      std::lock_guard<std::mutex> lock(*progress_mutex);
      progress(ev);
    }
  }
  *history = tr.history;
  *best_epoch = tr.best_epoch;
}

}  // namespace

TrainResult TrainBaseline(const TrainConfig& config, const Split& train, const Split& dev,
                          const fs::path& out_dir, const ProgressFn& progress) {
  if (config.epochs < 1) throw std::invalid_argument("--epochs must be at least 1 (got " + std::to_string(config.epochs) + ")");
  if (config.threads < 1) throw std::invalid_argument("--threads must be at least 1 (got " + std::to_string(config.threads) + ")");
  if (config.advice != nullptr && !config.dev_error)
    throw std::invalid_argument("advice models are chosen on dev by a test-time protocol: TrainConfig::dev_error is unset");
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (!fs::is_directory(out_dir)) throw std::runtime_error(out_dir.string() + ": cannot create output directory");
  const Vocabulary vocab = BuildVocabulary(train, config.min_word_count, UsesAdviceWords(config));
  TrainResult result;
  std::mutex mu;
  std::exception_ptr errors[2];
  // A target that reads the moved block is chosen on dev with the finished source model.
  const bool reads_moved_block = config.auto_model && config.target_source_feature;
  auto run = [&](int which) {
    try {
      const CoreTurn turn(config.cores, kQuantities[which]);
      if (which == 0)
        TrainOne(config, Quantity::kSource, vocab, train, dev, out_dir, progress, &mu, &result.source_history,
                 &result.source_best_epoch);
      else {
        std::optional<BaselineModel> source;  // the finished source model a target reading the moved block needs
        if (reads_moved_block) source = LoadBaselineModel(ModelDir(out_dir).Model(Quantity::kSource));
        TrainOne(config, Quantity::kTarget, vocab, train, dev, out_dir, progress, &mu, &result.target_history,
                 &result.target_best_epoch, source ? &*source : nullptr);
      }
    } catch (...) {
      errors[which] = std::current_exception();
    }
  };
  if (config.cores != nullptr) config.cores->Expect(2);
  if (config.threads >= 2 && !reads_moved_block) {
    std::thread t(run, 1);
    run(0);
    t.join();
  } else {
    run(0);
    if (!errors[0]) run(1);
  }
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
  json log = {{"name", config.name},
              {"seed", config.seed},
              {"epochs", config.epochs},
              {"threads", config.threads},
              {"vocab", vocab.size()},
              {"source", {{"best_epoch", result.source_best_epoch}, {"history", Trainer::HistoryJson(result.source_history)}}},
              {"target", {{"best_epoch", result.target_best_epoch}, {"history", Trainer::HistoryJson(result.target_history)}}}};
  WriteFileAtomic(ModelDir(out_dir).TrainLog(), log.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  return result;
}

std::string UnfinishedTraining(const fs::path& dir, TrainedPair which) {
  const ModelDir layout(dir);
  const bool regions = which == TrainedPair::kRegionClassifiers;
  const fs::path log_file = regions ? layout.RegionLog() : layout.TrainLog();
  std::optional<json> log;
  if (fs::exists(log_file)) {
    log = ReadJsonFileStrict(log_file.string());
    if (!log->is_object()) throw std::runtime_error(log_file.string() + ": not a training log (not a JSON object)");
  }
  std::string reasons;
  for (const auto q : kQuantities) {
    const std::string name = QuantityName(q);
    const fs::path ckpt = regions ? layout.RegionCheckpoint(q) : layout.Checkpoint(q);
    int logged = -1;  // epochs the log records for this model
    if (log && log->contains(name) && (*log)[name].is_object() && (*log)[name].contains("history") &&
        (*log)[name]["history"].is_array())
      logged = static_cast<int>((*log)[name]["history"].size());
    std::string reason;
    if (!fs::exists(ckpt)) {
      if (!log) reason = "no checkpoint";
    } else {
      const TensorFile f = ReadTensorFile(ckpt);
      json meta;
      try {
        meta = ParseJsonStrict(f.metadata);
        if (!meta.is_object() || !meta.contains("history") || !meta["history"].is_array())
          throw std::runtime_error("no history");
      } catch (const std::exception& e) {
        throw std::runtime_error(ckpt.string() + ": malformed checkpoint metadata: " + e.what());
      }
      const int done = static_cast<int>(meta["history"].size());
      const int planned = meta.contains("epochs") && meta["epochs"].is_number_integer() ? meta["epochs"].get<int>() : 0;
      if (!log || done != logged)
        reason = std::to_string(done) + (planned > 0 ? " of " + std::to_string(planned) : std::string()) + " epochs done";
    }
    if (reason.empty()) continue;
    reasons += std::string(reasons.empty() ? "" : "; ") + (regions ? "region classifier of the " : "") + name + " model: " + reason;
  }
  if (reasons.empty()) return "";
  std::string log_note;
  if (!log)
    log_note = "no " + log_file.filename().string();
  else
    log_note = log_file.filename().string() + " is of an earlier run of " +
               (log->contains("epochs") ? (*log)["epochs"].dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) : std::string("?")) + " epochs";
  return dir.string() + ": the training of its " + (regions ? "region classifiers" : "models") + " did not finish (" + reasons +
         "; " + log_note + ")";
}

bool FinishedRun(const TrainConfig& config, const Split& train, const fs::path& out_dir) {
  const ModelDir layout(out_dir);
  // The folder's own run first: killed mid-way, it is resumed (the one check every command uses).
  if (!layout.Trained() || !UnfinishedTraining(out_dir).empty()) return false;
  const Vocabulary vocab = BuildVocabulary(train, config.min_word_count, UsesAdviceWords(config));
  std::optional<BaselineModel> source;  // a target reading the moved block was selected with it
  if (config.auto_model && config.target_source_feature) source = LoadBaselineModel(layout.Model(Quantity::kSource));
  for (const auto q : kQuantities) {
    Trainer tr(config, q, vocab);
    if (q == Quantity::kTarget && source) tr.source_model = &*source;
    if (!tr.LoadCheckpoint(layout.Checkpoint(q))) return false;
    if (static_cast<int>(tr.history.size()) < config.epochs) return false;
    // A run trained longer holds this recipe's model only if its dev-best epoch is within the
    // recipe's epochs (then it is the best of those too).
    if (tr.best_epoch > config.epochs)
      throw std::runtime_error(layout.Checkpoint(q).string() + ": trained " + std::to_string(tr.history.size()) +
                               " epochs with its dev-best epoch " + std::to_string(tr.best_epoch) + ", past this recipe's " +
                               std::to_string(config.epochs) + " epochs");
  }
  return true;
}

std::vector<double> TrainBaselineInMemory(const TrainConfig& config, Quantity predicts,
                                          const Split& train, BaselineModel* model) {
  const Vocabulary vocab = BuildVocabulary(train, config.min_word_count, UsesAdviceWords(config));
  Trainer tr(config, predicts, vocab);
  const auto batches = EncodeMoves(vocab, train, predicts, tr.model.config, config);
  std::vector<double> losses;
  for (int epoch = 1; epoch <= config.epochs; ++epoch) losses.push_back(tr.RunEpoch(batches, epoch));
  if (model != nullptr) *model = tr.Scored();
  return losses;
}

}  // namespace blocks::learn
