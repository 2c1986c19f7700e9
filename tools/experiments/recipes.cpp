#include "experiments/recipes.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <stdexcept>

#include "blocks/agent/evaluate.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "common/files.h"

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
  // Dev, seeds 1 and 2 (docs/results/HISTORY.md): the top-to-bottom flips of the moves as well
  // (2,002 of the 4,986 instructions flip) take the source from 1.93 to 1.77 (median 1.33 to 0.82)
  // and leave the target's mean as it was (2.95 vs 2.96; median 2.51 vs 2.57).
  c->flip = true;
}

namespace {

// The paper scale's epochs of the families that bottom out early on dev. In the 60-epoch table of
// 2026-12-16 (3 seeds) their dev-best epochs were at most: M4 9, M5 7, M5-board 17, auto 20, with
// dev error rising after (M5 dev mean 2.73-2.79 at its best, 3.29-3.49 at epoch 20). Past the best
// epoch an epoch changes nothing the table keeps, so within these caps the models are bit-identical
// to the 60-epoch ones; a cached run trained longer is accepted only if its best epoch is within
// the cap (FinishedRun). The others train learn::TrainConfig's 60.
int PaperEpochs(Family f) {
  switch (f) {
    case Family::kM4: return 20;
    case Family::kM5: return 20;
    case Family::kM5Board: return 30;
    case Family::kM6: return 30;  // the second iteration
    case Family::kAuto: return 30;
    default: return learn::TrainConfig{}.epochs;
  }
}

// The demo's: minutes on 2 cores.
int QuickEpochs(Family f) {
  switch (f) {
    case Family::kM2: return 40;
    case Family::kM5: return 30;
    case Family::kAuto: return 20;
    default: return 10;
  }
}

constexpr int kSmokeEpochs = 1;
constexpr int kSmokeGroundingSteps = 500;
constexpr double kM9Jitter = 0.4;  // m; chosen on dev (seed 1, mean of the four +follow numbers: 3.55 vs 3.60 at 0, board-aware 2.96 vs 3.08)

learn::GroundingTrainConfig QuadrantGroundingPaper() {
  learn::GroundingTrainConfig c;
  c.steps = 100000;
  c.coordinate_scale = 200;
  c.final_lr_fraction = 0.01;
  return c;
}

}  // namespace

const char* FamilyPrefix(Family f) {
  switch (f) {
    case Family::kM2: return "m2";
    case Family::kM2Board: return "board";
    case Family::kAuto: return "auto";
    case Family::kM4: return "m4";
    case Family::kM5: return "m5";
    case Family::kM5Board: return "m5board";
    case Family::kM6: return "m6";
    case Family::kM9: return "m9";
    case Family::kM9Board: return "m9board";
  }
  return "?";
}

const char* ScaleName(Scale scale) {
  switch (scale) {
    case Scale::kPaper: return "paper";
    case Scale::kQuick: return "quick";
    case Scale::kSmoke: return "smoke";
  }
  return "?";
}

std::optional<Scale> ParseScale(const std::string& name) {
  for (const Scale s : {Scale::kPaper, Scale::kQuick, Scale::kSmoke})
    if (name == ScaleName(s)) return s;
  return std::nullopt;
}

std::optional<Family> ParseFamily(const std::string& prefix) {
  for (const Family f : kFamilies)
    if (prefix == FamilyPrefix(f)) return f;
  return std::nullopt;
}

PairRecipe Recipe(Family family, Scale scale, const RecipeInputs& in) {
  PairRecipe r;
  learn::TrainConfig& c = r.config;
  c.seed = static_cast<uint64_t>(in.seed);
  c.threads = in.threads;
  if (scale == Scale::kQuick && family == Family::kM2) {
    // The demo's quick baseline is learn::TrainConfig's model (absent slots masked, loss scale 1),
    // not the faithful padding: the one it has always trained, whose figures the README shows.
  } else {
    switch (family) {
      case Family::kM2:
        c.name = "M2";
        learn::MakeBiskFaithful(&c.model);
        break;
      case Family::kM2Board:
        c.name = "M2-board";
        c.model.board_features = kBoardFeatures;
        break;
      case Family::kAuto:
        ApplyAutoRecipe(&c);
        break;
      case Family::kM4:
        c.name = "M4";
        r.protocol = learn::AdviceProtocol::kM4;
        break;
      case Family::kM5:
      case Family::kM5Board:
        c.name = family == Family::kM5 ? "M5" : "M5-board";
        if (family == Family::kM5Board) c.model.board_features = kBoardFeatures;
        r.protocol = learn::AdviceProtocol::kM5;
        r.grounding = in.grounding;
        break;
      case Family::kM6:
        c.name = "M6";
        c.advise_when_wrong = true;
        r.protocol = learn::AdviceProtocol::kM6;
        r.grounding = in.grounding;
        r.init_dir = in.init_dir;
        break;
      case Family::kM9:
      case Family::kM9Board:
        c.name = family == Family::kM9 ? "M9" : "M9-board";
        if (family == Family::kM9Board) c.model.board_features = kBoardFeatures;
        c.centred_squares = true;
        c.square_jitter = kM9Jitter;
        r.protocol = learn::AdviceProtocol::kM5;
        r.grounding = in.grounding;
        break;
    }
  }
  c.epochs = scale == Scale::kPaper ? PaperEpochs(family) : scale == Scale::kQuick ? QuickEpochs(family) : kSmokeEpochs;
  if (in.epochs > 0) c.epochs = in.epochs;
  return r;
}

learn::GroundingTrainConfig GroundingRecipe(GroundingFamily family, Scale scale, int steps) {
  learn::GroundingTrainConfig c;
  switch (family) {
    case GroundingFamily::kQuadrants:
      c = QuadrantGroundingPaper();
      if (scale == Scale::kQuick) {
        c.steps = 6000;
        c.final_lr_fraction = 0.05;  // a short run decays less
      }
      break;
    case GroundingFamily::kSquares:
      c = QuadrantGroundingPaper();
      c.steps = 600000;  // held-out 99.69% at 150k, 99.87% at 300k (256 wide)
      // Narrower than the quadrants' model (embedding 64 and LSTM 96 against 100 and 256): a step 4.7
      // times faster, still over the 99.9% bar on held-out phrasings (RESULTS, "Input-specific
      // squares"); this model is the table's longest chain.
      c.embed = 64;
      c.hidden = 96;
      c.centred_squares = true;
      c.points_per_sentence = 32;
      // The examples symmetric about the squares' borders, their filler words dropped, a centre's
      // numbers entering as their values (HISTORY, "Input-specific squares: the recipes tried").
      c.square_sampling = learn::SquareSampling::kSymmetric;
      c.square_word_dropout = 0.2;
      c.number_values = true;
      if (scale == Scale::kQuick) c.steps = 60000;
      break;
    case GroundingFamily::kCorrective:
      c.steps = 5000;
      if (scale == Scale::kQuick) c.steps = 2000;
      break;
  }
  if (scale == Scale::kSmoke) c.steps = kSmokeGroundingSteps;
  if (steps > 0) c.steps = steps;
  return c;
}

learn::GroundingKind GroundingKindOf(GroundingFamily family) {
  return family == GroundingFamily::kCorrective ? learn::GroundingKind::kCorrective : learn::GroundingKind::kRestrictive;
}

const char* GroundingFamilyName(GroundingFamily family) {
  switch (family) {
    case GroundingFamily::kQuadrants: return "quadrants";
    case GroundingFamily::kSquares: return "squares";
    case GroundingFamily::kCorrective: return "corrective";
  }
  return "?";
}

std::optional<GroundingFamily> ParseGroundingFamily(const std::string& name) {
  for (const auto f : {GroundingFamily::kQuadrants, GroundingFamily::kSquares, GroundingFamily::kCorrective})
    if (name == GroundingFamilyName(f)) return f;
  return std::nullopt;
}

learn::RegionTrainConfig RegionsRecipe(Scale scale, int seed, int threads, int epochs) {
  learn::RegionTrainConfig c;
  c.seed = static_cast<uint64_t>(seed);
  c.threads = threads;
  if (scale == Scale::kQuick) c.epochs = 10;
  if (scale == Scale::kSmoke) c.epochs = kSmokeEpochs;
  if (epochs > 0) c.epochs = epochs;
  return c;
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

double PairEpochCoreSeconds(const std::string& family) {
  struct FamilyCost {
    const char* family;
    double epoch_core_seconds;
  };
  static constexpr FamilyCost kCosts[] = {{"m2", 4.7}, {"board", 4.7}, {"m4", 5.5},   {"m5", 5.1},      {"m5board", 5.2},
                                          {"m6", 5.5}, {"auto", 6.0},  {"m9", 5.4},   {"m9board", 5.5}, {"regions", 4.4}};
  for (const FamilyCost& c : kCosts)
    if (family == c.family) return c.epoch_core_seconds;
  throw std::invalid_argument("no training cost for the model family " + family);
}

namespace {

// The caller's progress, or one of its own for a single step (finished when the trainer returns).
struct ProgressFor {
  ProgressFor(TrainingProgress* given, size_t given_step, const std::string& name) {
    if (given != nullptr) {
      progress = given;
      step = given_step;
      return;
    }
    own = std::make_unique<TrainingProgress>(stdout);
    progress = own.get();
    step = own->Plan(name, 1.0, false);
  }
  void Done() {
    if (!own) return;
    own->Finish(step);
    own->End();
  }
  std::unique_ptr<TrainingProgress> own;
  TrainingProgress* progress = nullptr;
  size_t step = 0;
};

}  // namespace

learn::TrainResult TrainPair(const PairRecipe& r, const Splits& data, const fs::path& out, TrainingProgress* progress, size_t step) {
  const std::unique_ptr<PreparedPair> p = PreparePair(r);
  const learn::TrainConfig& config = p->config;
  // Two runs on one folder would race on its checkpoints and best models.
  const DirectoryLock lock(out);
  // The frozen grounding model travels with the end-to-end model.
  if (p->grounding) learn::SaveGroundingModel(learn::ModelDir(out).Grounding(p->grounding->config.kind), *p->grounding);
  ProgressFor pf(progress, step, out.filename().string());
  char line[512];
  std::snprintf(line, sizeof line, "training %s (source and target models): %zu train / %zu dev instructions, %d epochs, seed %llu, "
                "%d thread(s) -> %s", config.name.c_str(), data.train.examples.size(), data.dev.examples.size(), config.epochs,
                static_cast<unsigned long long>(config.seed), config.threads, out.c_str());
  pf.progress->Say(line);
  learn::TrainResult result = learn::TrainBaseline(config, data.train, data.dev, out, pf.progress->PairSink(pf.step, config.name));
  pf.Done();
  return result;
}

learn::RegionTrainResult TrainRegions(const learn::RegionTrainConfig& config, const Splits& data, const fs::path& out,
                                      TrainingProgress* progress, size_t step) {
  const DirectoryLock lock(out);  // two runs on one folder would race on its checkpoints
  ProgressFor pf(progress, step, out.filename().string());
  learn::RegionTrainResult result = learn::TrainRegionClassifiers(config, data.train, data.dev, out,
                                                                  pf.progress->RegionSink(pf.step, "regions"));
  pf.Done();
  return result;
}

std::array<learn::BaselineModel, 2> LoadTrainedPair(const PairRecipe& r, const fs::path& out) {
  const learn::ModelDir layout(out);
  const std::string remedy = " (a file of the trained pair in " + out.string() + ": move that folder away to retrain it)";
  std::array<learn::BaselineModel, 2> models;
  try {
    for (const auto q : learn::kQuantities) models[static_cast<size_t>(q)] = learn::LoadBaselineModel(layout.Model(q));
    if (r.protocol == learn::AdviceProtocol::kM5 || r.protocol == learn::AdviceProtocol::kM6) {
      const fs::path file = layout.Grounding(r.protocol == learn::AdviceProtocol::kM5 ? learn::GroundingKind::kRestrictive
                                                                                       : learn::GroundingKind::kCorrective);
      const uint32_t have = learn::GroundingFingerprint(learn::LoadGroundingModel(file));
      for (const auto q : learn::kQuantities)
        if (models[static_cast<size_t>(q)].grounding_fingerprint != have)
          throw std::runtime_error(file.string() + ": not the grounding model " + layout.Model(q).filename().string() +
                                   " was trained with (fingerprint " + std::to_string(have) + ", the model's " +
                                   std::to_string(models[static_cast<size_t>(q)].grounding_fingerprint) + ")");
    }
  } catch (const std::exception& e) {
    throw std::runtime_error(e.what() + remedy);
  }
  return models;
}

bool FinishedPair(const PairRecipe& r, const Splits& data, const fs::path& out) {
  try {
    return learn::FinishedRun(PreparePair(r)->config, data.train, out);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(out.string() + ": not a finished run of this recipe (another recipe, or a checkpoint or log cut or overwritten); move it away to retrain it. " + e.what());
  }
}

learn::GroundingModel TrainGroundingFile(learn::GroundingKind kind, const learn::GroundingTrainConfig& config,
                                         const fs::path& file, const std::atomic<bool>* cancel, TrainingProgress* progress,
                                         size_t step) {
  const DirectoryLock lock(file.has_parent_path() ? file.parent_path() : fs::path("."), file.filename().string());
  fs::path checkpoint = file;
  checkpoint.replace_extension(".ckpt");
  ProgressFor pf(progress, step, file.string());
  if (fs::exists(checkpoint)) pf.progress->Say("resuming from " + checkpoint.string());
  constexpr int kReportEvery = 500;  // steps
  // Progress names the file: two models of one kind (the table's quadrant and squares models) may
  // train side by side.
  const std::string label = (file.parent_path().filename() / file.stem()).string();
  int64_t start = -1;  // the step this process started after (a resumed run's checkpoint)
  const learn::GroundingModel m = learn::TrainGrounding(kind, config, [&](int64_t step_done, double loss, double acc) {
    if (cancel != nullptr && cancel->load()) throw std::runtime_error(file.string() + ": training cancelled (its checkpoint resumes it)");
    if (start < 0) start = std::max<int64_t>(0, step_done - kReportEvery);
    char status[128];
    std::snprintf(status, sizeof status, "step %lld/%d loss %.4f batch accuracy %.3f", static_cast<long long>(step_done), config.steps,
                  loss, acc);
    pf.progress->GroundingStep(pf.step, label, static_cast<double>(step_done) / static_cast<double>(config.steps),
                               static_cast<double>(start) / static_cast<double>(config.steps), status);
  }, kReportEvery, checkpoint);
  learn::SaveGroundingModel(file, m);
  fs::remove(checkpoint);  // the model is there: nothing to resume
  pf.Done();
  pf.progress->Say("wrote " + file.string());
  return m;
}

}  // namespace blocks::tools
