// How a model directory is trained: one function per kind, shared by `blocks train` and
// `blocks table` (which trains whatever its directory does not hold yet). Every step resumes from
// its checkpoints.
#pragma once

#include <array>
#include <atomic>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "blocks/learn/advice_model.h"
#include "blocks/learn/data.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/region_classifier.h"
#include "blocks/learn/train.h"
#include "experiments/training_progress.h"

namespace blocks::tools {

// The recipe registry: every trained family at a scale comes from here, and `table`, `cv`,
// `demo`, `train` and the reproduce scripts (through `train grounding --recipe`) ask it. The
// choices behind each number are in docs/RESULTS.md and docs/results/HISTORY.md.
enum class Family { kM2, kM2Board, kAuto, kM4, kM5, kM5Board, kM6, kM9, kM9Board };
// kPaper: the table's and cross-validation's recipes. kQuick: the demo's (minutes on 2 cores: the
// paper's recipe with fewer epochs, the quadrants' grounding model with fewer steps). kSmoke: the
// tests' (one epoch, 500 grounding steps: seconds).
enum class Scale { kPaper, kQuick, kSmoke };
// "paper", "quick", "smoke" (`train recipe --scale`, `train grounding --scale`), and back.
const char* ScaleName(Scale scale);
std::optional<Scale> ParseScale(const std::string& name);

// The table's model directory prefix of a family: m2, board, auto, m4, m5, m5board, m6, m9, m9board
// (`train recipe --family`), and back (nullopt: no such family).
const char* FamilyPrefix(Family family);
std::optional<Family> ParseFamily(const std::string& prefix);
inline constexpr Family kFamilies[] = {Family::kM2, Family::kM2Board, Family::kAuto, Family::kM4, Family::kM5,
                                       Family::kM5Board, Family::kM6, Family::kM9, Family::kM9Board};

// What a family's recipe is trained from besides its scale.
struct RecipeInputs {
  int seed = 1;
  int threads = 2;
  int epochs = 0;                   // > 0: instead of the scale's epochs
  std::filesystem::path grounding;  // M5, M5-board, M9, M9-board: the frozen grounding model; M6: the corrective one
  std::filesystem::path init_dir;   // M6: the M2 pair it continues
};
struct PairRecipe;
PairRecipe Recipe(Family family, Scale scale, const RecipeInputs& inputs);

// The three grounding models: the quadrants' (M5), the input-specific squares' (M9) and the
// corrective one (M6). `steps` > 0: instead of the scale's.
enum class GroundingFamily { kQuadrants, kSquares, kCorrective };
learn::GroundingTrainConfig GroundingRecipe(GroundingFamily family, Scale scale, int steps = 0);
learn::GroundingKind GroundingKindOf(GroundingFamily family);
// "quadrants", "squares", "corrective" (`train grounding --recipe`), and back (nullopt: no such name).
const char* GroundingFamilyName(GroundingFamily family);
std::optional<GroundingFamily> ParseGroundingFamily(const std::string& name);

// The region classifiers of self-generated advice (M7, M8). `epochs` > 0: instead of the scale's.
learn::RegionTrainConfig RegionsRecipe(Scale scale, int seed, int threads, int epochs = 0);

// The no-person model's options (the choices were made on dev): relational block features
// embedded in 64 dimensions, a small encoder (embeddings 64, LSTM 128) with word attention, every
// training move also mirrored left to right and those moves flipped top to bottom where their
// words allow, word dropout 0.2, both heads read out by the mixture's mean and trained on its
// distance to gold. Sets no epochs (`train auto` keeps its own default).
void ApplyAutoRecipe(learn::TrainConfig* config);

// What each training step costs, for a whole run's ETA (RunProgress; `table`, `demo`): core-seconds
// on the reference machine (2-core AMD EPYC, Release; RESULTS, "Progress and ETA of a whole run"),
// per epoch of a pair's two models and per grounding step. Only their ratios matter: the ETA scales
// them by the run's own rate.
// The family is a table's model directory prefix: m2, board, m4, m5, m5board, m6, auto, m9, m9board, regions.
double PairEpochCoreSeconds(const std::string& family);
inline constexpr double kRestrictiveStepCoreSeconds = 0.0027;
inline constexpr double kCorrectiveStepCoreSeconds = 0.0016;
inline constexpr double kSquaresStepCoreSeconds = 0.00083;  // 3.9 ms when 256 wide; 64 / 96: 0.59 ms against 2.77 (2026-12-22)

struct Splits {
  learn::Split train, dev;
};

// An end-to-end pair. `protocol` kNone: the baseline (M2, M2-board). M4: advice tokens. M5:
// restrictive advice read by `grounding` (copied into the directory as the frozen model; with
// config.centred_squares: input-specific squares, the paper's M9). M6: corrective advice read by
// `grounding`, continuing the pair in `init_dir`. The epoch is chosen on dev by the matching
// test-time protocol (agent::DevSelection).
struct PairRecipe {
  learn::TrainConfig config;
  learn::AdviceProtocol protocol = learn::AdviceProtocol::kNone;
  std::filesystem::path grounding;  // M5, M6
  std::filesystem::path init_dir;   // M6
};
// Progress: each trainer here reports as step `step` of `progress` (its epochs or steps and its
// messages; the caller planned the step and finishes it); without one, on a progress of its own
// (stdout) for that one step.
learn::TrainResult TrainPair(const PairRecipe& recipe, const Splits& data, const std::filesystem::path& out,
                             TrainingProgress* progress = nullptr, size_t step = 0);

inline constexpr int kBoardFeatures = 32;  // M2-board's, M5-board's and M9-board's board features

// The region classifiers (source and target) into `out`, locked against a second run on it.
learn::RegionTrainResult TrainRegions(const learn::RegionTrainConfig& config, const Splits& data, const std::filesystem::path& out,
                                      TrainingProgress* progress = nullptr, size_t step = 0);

// What a pair trains from: the recipe's configuration with its frozen grounding model, advice
// setup and M6's first iteration loaded (owned here; `config` points into it, so it does not move).
struct PreparedPair {
  learn::TrainConfig config;
  std::unique_ptr<learn::GroundingModel> grounding;
  std::unique_ptr<learn::AdviceSetup> advice;
  learn::BaselineModel init[2];  // by learn::Quantity (M6)
};
std::unique_ptr<PreparedPair> PreparePair(const PairRecipe& recipe);

// Whether `out` holds a finished run of this very recipe (its checkpoints' identity: every option,
// the seed, the grounding model's and M6's first iteration's fingerprints, every epoch done).
// A run of another recipe, or a checkpoint or log that cannot be read, throws std::runtime_error
// naming `out` ("not a finished run of this recipe ...; move it away to retrain it") and the cause.
bool FinishedPair(const PairRecipe& recipe, const Splits& data, const std::filesystem::path& out);

// The files a trained pair's evaluation reads from `out`, each loaded and so checked (magic,
// version, checksum): both models (by learn::Quantity) and, for M5 and M6, the frozen grounding
// model beside them, which must be the one they were trained with (its fingerprint as they record
// it). A cached step is judged by them: a file deleted, cut or overwritten after training throws,
// naming the file and saying to move `out` away, where it would otherwise pass as done and fail
// only when the tables are assembled, at every rerun.
std::array<learn::BaselineModel, 2> LoadTrainedPair(const PairRecipe& recipe, const std::filesystem::path& out);

// A grounding model written to `file` (atomically). An interrupted run resumes from `file` with
// the extension .ckpt (written every 10,000 steps, removed once the model is written). Reports
// every 500 steps (the share done, and the share done before this run when resumed), where a
// raised `cancel` stops it with an exception.
learn::GroundingModel TrainGroundingFile(learn::GroundingKind kind, const learn::GroundingTrainConfig& config,
                                         const std::filesystem::path& file, const std::atomic<bool>* cancel = nullptr,
                                         TrainingProgress* progress = nullptr, size_t step = 0);

}  // namespace blocks::tools
