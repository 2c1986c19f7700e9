#include "recipes.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>

#include "blocks/agent/evaluate.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "cli_util.h"

namespace blocks::tools {

namespace fs = std::filesystem;

void ApplyAutoRecipe(learn::TrainConfig* c) {
  c->name = "auto";
  c->auto_model = true;
  c->auto_features = learn::BlockFeatureSet::kRelational;
  c->model.board_features = 64;
  c->model.embed = 64;
  c->model.hidden = 128;
  c->model.attention = true;  // dev (seed 1): source 2.09 vs 3.19 without, target 3.11 vs 3.27
  c->mirror = true;
  c->word_dropout = 0.2;
  // Mean readouts: on dev (seed 1) source 3.19 vs 3.40 and target 3.27 vs 3.38 (mean error) with the mode.
  c->source_readout = learn::MixtureReadout::kMean;
  c->target_readout = learn::MixtureReadout::kMean;
  // Dev, seeds 1 and 2 (docs/RESULTS.md): a shuffled move order (source 2.06 vs 2.11), the readout
  // trained on its distance to gold (with the shuffle: source 1.93 at weight 2, target 3.09 at 1,
  // vs 2.06 / 3.10 without) and a larger target LSTM (target 2.96 vs 3.09; the source prefers 128).
  c->shuffle = true;
  c->source_readout_loss = 2.0;
  c->target_readout_loss = 1.0;
  c->target_hidden = 256;
  // Dev, seeds 1 and 2 (docs/RESULTS.md, fourth round): the top-to-bottom flips of the moves as well
  // (2,002 of the 4,986 instructions flip) take the source from 1.93 to 1.77 (median 1.33 to 0.82)
  // and leave the target's mean as it was (2.95 vs 2.96; median 2.51 vs 2.57).
  c->flip = true;
}

PairRecipe NoAdviceRecipe(NoAdviceFamily family, int seed, int threads, int epochs) {
  PairRecipe r;
  learn::TrainConfig& c = r.config;
  c.seed = static_cast<uint64_t>(seed);
  c.threads = threads;
  switch (family) {
    case NoAdviceFamily::kM2:
      c.name = "M2";
      learn::MakeBiskFaithful(&c.model);
      break;
    case NoAdviceFamily::kM2Board:
      c.name = "M2-board";
      c.model.board_features = kBoardFeatures;
      break;
    case NoAdviceFamily::kAuto:
      c.epochs = kAutoEpochs;
      ApplyAutoRecipe(&c);  // (sets no epochs)
      break;
  }
  if (epochs > 0) c.epochs = epochs;
  return r;
}

std::unique_ptr<PreparedPair> PreparePair(const PairRecipe& r) {
  auto p = std::make_unique<PreparedPair>();
  learn::TrainConfig& config = p->config;
  config = r.config;
  if (r.protocol != learn::AdviceProtocol::kNone) {
    if (r.protocol == learn::AdviceProtocol::kM5 || r.protocol == learn::AdviceProtocol::kM6) {
      const auto kind = r.protocol == learn::AdviceProtocol::kM5 ? learn::GroundingKind::kRestrictive : learn::GroundingKind::kCorrective;
      const char* name = learn::AdviceProtocolName(r.protocol);
      if (r.grounding.empty())
        throw std::invalid_argument(std::string(name) + " needs --grounding FILE (a " + learn::GroundingKindName(kind) + " grounding model)");
      p->grounding = std::make_unique<learn::GroundingModel>(learn::LoadGroundingModel(r.grounding));
      if (p->grounding->config.kind != kind)
        throw std::invalid_argument(r.grounding.string() + ": a " + learn::GroundingKindName(p->grounding->config.kind) +
                                    " grounding model; " + name + " needs a " + learn::GroundingKindName(kind) + " one");
    }
    if (r.protocol == learn::AdviceProtocol::kM6) {
      // The paper's first iteration is a trained M2 pair; the second continues it with advice.
      if (r.init_dir.empty()) throw std::invalid_argument("M6 needs --init DIR (a trained M2 pair to continue)");
      for (const auto q : learn::kQuantities) {
        learn::BaselineModel& init = p->init[static_cast<int>(q)];
        init = learn::LoadBaselineModel(learn::ModelDir(r.init_dir).Model(q));
        if (init.advice != learn::AdviceProtocol::kNone)
          throw std::invalid_argument(r.init_dir.string() + ": --init takes a model pair trained without advice (M2)");
        config.init[static_cast<int>(q)] = &init;
      }
      config.model = p->init[0].config;
    } else if (!r.init_dir.empty()) {
      throw std::invalid_argument("--init continues a trained pair with corrective advice (--protocol M6)");
    }
    if (config.centred_squares && (r.protocol != learn::AdviceProtocol::kM5 || !p->grounding->config.centred_squares))
      throw std::invalid_argument("--centred-squares trains an M5 model with a grounding model whose language has the "
                                  "squares (train grounding --centred-squares)");
    p->advice = std::make_unique<learn::AdviceSetup>(r.protocol, p->grounding.get());
    config.advice = p->advice.get();
    config.dev_error = agent::DevSelection(
        *p->advice, config.centred_squares ? agent::Protocol::kInputSpecific : agent::DefaultProtocol(r.protocol), config.seed,
        config.select_with_follow, config.follow_margin);
  }
  return p;
}

learn::TrainResult TrainPair(const PairRecipe& r, const Splits& data, const fs::path& out, const learn::ProgressFn& on_epoch) {
  const std::unique_ptr<PreparedPair> p = PreparePair(r);
  const learn::TrainConfig& config = p->config;
  // Two runs on one folder would race on its checkpoints and best models.
  const DirectoryLock lock(out);
  // The frozen grounding model travels with the end-to-end model.
  if (p->grounding) learn::SaveGroundingModel(learn::ModelDir(out).Grounding(p->grounding->config.kind), *p->grounding);
  std::printf("training %s (source and target models): %zu train / %zu dev instructions, %d epochs, seed %llu, "
              "%d thread(s) -> %s\n",
              config.name.c_str(), data.train.examples.size(), data.dev.examples.size(), config.epochs,
              static_cast<unsigned long long>(config.seed), config.threads, out.c_str());
  std::fflush(stdout);
  return learn::TrainBaseline(config, data.train, data.dev, out, [&](const learn::ProgressEvent& ev) {
    PrintEpoch(ev);
    if (on_epoch) on_epoch(ev);
  });
}

learn::RegionTrainResult TrainRegions(const learn::RegionTrainConfig& config, const Splits& data, const fs::path& out,
                                      const learn::RegionProgressFn& on_epoch) {
  const DirectoryLock lock(out);  // two runs on one folder would race on its checkpoints
  return learn::TrainRegionClassifiers(config, data.train, data.dev, out,
                                       [&](learn::Quantity q, const learn::RegionEpoch& e, int epochs, double eta) {
                                         PrintRegionEpoch(q, e, epochs, eta);
                                         if (on_epoch) on_epoch(q, e, epochs, eta);
                                       });
}

bool FinishedPair(const PairRecipe& r, const Splits& data, const fs::path& out) {
  return learn::FinishedRun(PreparePair(r)->config, data.train, out);
}

learn::GroundingModel TrainGroundingFile(learn::GroundingKind kind, const learn::GroundingTrainConfig& config,
                                         const fs::path& file, const std::atomic<bool>* cancel,
                                         const std::function<void(double, double)>& progress) {
  const DirectoryLock lock(file.has_parent_path() ? file.parent_path() : fs::path("."), file.filename().string());
  const auto t0 = std::chrono::steady_clock::now();
  fs::path checkpoint = file;
  checkpoint.replace_extension(".ckpt");
  if (fs::exists(checkpoint)) std::printf("resuming from %s\n", checkpoint.c_str());
  constexpr int kReportEvery = 500;  // steps
  // Progress names the file: two models of one kind (the table's quadrant and squares models) may
  // train side by side.
  const std::string label = (file.parent_path().filename() / file.stem()).string();
  int64_t start = -1;  // the step this process started after (a resumed run's checkpoint)
  const learn::GroundingModel m = learn::TrainGrounding(kind, config, [&](int64_t step, double loss, double acc) {
    if (cancel != nullptr && cancel->load()) throw std::runtime_error(file.string() + ": training cancelled (its checkpoint resumes it)");
    if (start < 0) start = std::max<int64_t>(0, step - kReportEvery);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("[%s] step %6lld/%d  loss %.5f  train-batch accuracy %.4f  ETA %s\n", label.c_str(),
                static_cast<long long>(step), config.steps, loss, acc,
                FormatDuration(s / static_cast<double>(step - start) * static_cast<double>(config.steps - step)).c_str());
    std::fflush(stdout);
    if (progress)
      progress(static_cast<double>(step) / static_cast<double>(config.steps), static_cast<double>(start) / static_cast<double>(config.steps));
  }, kReportEvery, checkpoint);
  learn::SaveGroundingModel(file, m);
  fs::remove(checkpoint);  // the model is there: nothing to resume
  std::printf("wrote %s\n", file.c_str());
  return m;
}

}  // namespace blocks::tools
