// Training the baseline (source and target models) with dev-set epoch selection, resumable
// checkpoints and progress reporting.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "blocks/learn/advice_model.h"
#include "blocks/learn/baseline.h"
#include "blocks/learn/core_share.h"
#include "blocks/learn/metric.h"
#include "blocks/learn/optim.h"

namespace blocks::learn {

struct TrainConfig {
  std::string name = "M2";
  int epochs = 60;
  uint64_t seed = 1;
  int threads = 1;           // source and target models train concurrently when >= 2
  // Not part of the recipe (no model depends on it): with a share, each model trains only while it
  // holds a turn of it (core_share.h).
  CoreShare* cores = nullptr;
  int min_word_count = 2;    // train words seen fewer times map to <unk>
  double clip_norm = 5.0;
  bool shuffle = false;      // move order within an epoch
  AdamConfig adam;
  BaselineConfig model;      // vocab is filled in from the data
  // The no-person model "auto": each head's configuration is `model` through MakeAuto (the source
  // a block choice without offset, the target a reference mixture with per-block offsets).
  bool auto_model = false;
  // Augmentation and regularisation (defaults off: the faithful recipe has neither).
  bool mirror = false;         // train on every move and its mirror image (WithMirroredMoves)
  bool flip = false;           // also on the top-to-bottom flips of those moves (WithFlippedMoves)
  double word_dropout = 0.0;   // each training word becomes <unk> with this probability
  double source_sigma = 0.25;  // block lengths: the auto heads' mixture standard deviations
  double target_sigma = 1.0;
  double source_readout_loss = 0.0;  // the auto heads' BaselineConfig::readout_loss
  double target_readout_loss = 0.0;
  int target_hidden = 0;  // > 0: the auto target model's LSTM size (the source keeps model.hidden)
  // The auto heads' BaselineConfig::mirror_average (the readout averaged with the mirror image's).
  bool source_mirror_average = false;
  bool target_mirror_average = false;
  // The auto target model reads which block is moved (BaselineConfig::source_feature): the gold
  // source in training; on dev (the epoch choice) and after, the trained source model's likeliest
  // block. The source model then trains first and the target after it.
  bool target_source_feature = false;
  bool target_landmarks = false;  // the auto target's BaselineConfig::landmarks
  double target_source_aux = 0.0;  // the auto target's BaselineConfig::source_aux
  int source_relation = 0;  // the auto heads' BaselineConfig::relation (a second hop over the blocks)
  int target_relation = 0;
  // > 0: the decay d of an exponential moving average of the parameters (Polyak averaging), taken
  // after every step as avg = d' avg + (1 - d') params with d' = min(d, (1 + t) / (10 + t)) at Adam
  // step t; the average is what dev evaluates and what the model files hold.
  double weight_average = 0.0;
  BlockFeatureSet auto_features = BlockFeatureSet::kRelational;
  MixtureReadout source_readout = MixtureReadout::kMode;  // the epoch is chosen on dev with this readout
  MixtureReadout target_readout = MixtureReadout::kMode;
  int max_train_moves = -1;  // for tiny runs: use only the first N training moves (-1 = all)
  // Advice models (M4, M5): each epoch a fresh random `advice_fraction` of the training examples
  // gets correct quadrant advice.
  const AdviceSetup* advice = nullptr;
  double advice_fraction = 0.5;
  // M6, the second of the paper's two iterations: start from these trained models (source,
  // target; the first iteration, an M2 pair) and continue training with corrective advice. Each
  // epoch the advised examples are told the direction that moves the model's current unadvised
  // prediction towards gold (DirectionTowards). Their vocabulary is kept.
  const BaselineModel* init[2] = {nullptr, nullptr};
  // Restrictive advice in training names the gold's quadrant (M4, M5), or (M9) an input-specific
  // square around the gold coordinate shifted by a uniform random offset of up to `square_jitter`
  // m in x and z (0: centred on the gold, as the paper's released code trains it), so the square
  // holds the gold anywhere inside it, as a square centred on a prediction does.
  bool centred_squares = false;
  double square_jitter = 0.0;  // m
  // M6: advise exactly the examples whose current prediction lies in the wrong quadrant (as the
  // test-time person does) instead of a random `advice_fraction`.
  bool advise_when_wrong = false;
  // The dev error an epoch is chosen by. Null: the model's own predictions. Advice models are
  // chosen by the test-time protocol, which the agent layer runs (agent::DevSelection): a person
  // advising where the prediction is wrong, and, with `select_with_follow`, the agent following
  // that advice with `follow_margin`. The two fields describe the selection in the checkpoint's
  // identity, so a resumed run selects with the same agent.
  std::function<ErrorSummary(const BaselineModel&, const Split&)> dev_error;
  bool select_with_follow = false;
  double follow_margin = kFollowMargin;  // m
};

// The moves one epoch trains on: `train`, with TrainConfig::mirror followed by its mirror image
// (WithMirroredMoves), with TrainConfig::flip followed by those moves' top-to-bottom flips (WithFlippedMoves).
Split TrainingMoves(const Split& train, const TrainConfig& config);

struct EpochRecord {
  int epoch = 0;             // 1-based
  double train_loss = 0.0;   // mean squared error, m^2
  double dev_mean = 0.0;     // block lengths
  double dev_median = 0.0;
  double seconds = 0.0;
};

struct ProgressEvent {
  Quantity predicts = Quantity::kSource;
  EpochRecord record;
  int epochs = 0;
  double eta_seconds = 0.0;
  bool improved = false;
};
using ProgressFn = std::function<void(const ProgressEvent&)>;

struct TrainResult {
  std::vector<EpochRecord> source_history;
  std::vector<EpochRecord> target_history;
  int source_best_epoch = 0;
  int target_best_epoch = 0;
};

// Trains both models. With `out_dir` set, writes `<out>/source.blkm`, `<out>/target.blkm` (the
// dev-best epochs), `<out>/{source,target}.ckpt` after every epoch (resumed from when present and
// compatible) and `<out>/train_log.json`. Throws if out_dir cannot be written.
TrainResult TrainBaseline(const TrainConfig& config, const Split& train, const Split& dev,
                          const std::filesystem::path& out_dir, const ProgressFn& progress);

// Whether `out_dir` holds a finished run of exactly this configuration: both models, the log, and
// both checkpoints with every epoch done. A cache check (demo, table) that looks only at the files
// would reuse models of an older recipe. False when something is missing or epochs remain (a
// TrainBaseline call resumes it); throws std::runtime_error naming the checkpoint and both
// configurations when a checkpoint belongs to another configuration. Advice runs need `config`
// as TrainPair completes it (its advice setup).
bool FinishedRun(const TrainConfig& config, const Split& train, const std::filesystem::path& out_dir);

// Whether the training that wrote a model directory's pair finished, from its files alone (no
// configuration: for a command about to use the models). A run writes its log (train_log.json;
// regions_log.json for the region classifiers) only when every epoch is done, and a checkpoint
// after each epoch; a finished run's log covers every epoch its checkpoints hold. Returns "" when
// finished, else the reason naming each unfinished model with its epochs done of its run's ("no
// log": killed before the end; a log with fewer epochs: a later run, resumed for more epochs, was
// killed). A pair with neither checkpoints nor log (copied without them) cannot be told finished
// and is reported too. FinishedRun (demo, table) starts from this check. Throws naming the file
// for an unreadable checkpoint or log.
enum class TrainedPair { kModels, kRegionClassifiers };
std::string UnfinishedTraining(const std::filesystem::path& dir, TrainedPair which = TrainedPair::kModels);

// Trains one model in memory; the tiny golden run and the benchmark use it. Returns the mean
// training loss of each epoch.
std::vector<double> TrainBaselineInMemory(const TrainConfig& config, Quantity predicts,
                                          const Split& train, BaselineModel* model);


}  // namespace blocks::learn
