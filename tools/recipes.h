// How a model directory is trained: one function per kind, shared by `blocks train` and
// `blocks table` (which trains whatever its directory does not hold yet). Every step resumes from
// its checkpoints.
#pragma once

#include <array>
#include <atomic>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "blocks/learn/advice_model.h"
#include "blocks/learn/data.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/region_classifier.h"
#include "blocks/learn/train.h"
#include "training_progress.h"

namespace blocks::tools {

// The no-person model "auto" as `train auto`, `table` and `demo` train it by default (the choices
// were made on dev; docs/RESULTS.md): relational block features embedded in 64 dimensions, a
// small encoder (embeddings 64, LSTM 128) with word attention, every training move also mirrored
// left to right and those moves flipped top to bottom where their words allow, word dropout 0.2,
// both heads read out by the mixture's mean and trained on its distance to gold.
void ApplyAutoRecipe(learn::TrainConfig* config);

// The table's three grounding models (docs/RESULTS.md has the choices behind each number): the
// quadrants' (M5), the input-specific squares' (M9) and the corrective one (M6), each with its
// recipe's number of steps.
learn::GroundingTrainConfig QuadrantGroundingRecipe();
learn::GroundingTrainConfig SquaresGroundingRecipe();
learn::GroundingTrainConfig CorrectiveGroundingRecipe();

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

// The table's pairs without advice, shared by `table` and `cv`: the faithful M2 (Bisk's code as
// published), M2 with the board-aware features, and the no-person model. `epochs` > 0 overrides
// the recipe's (smoke tests); the seed and thread count are the run's.
enum class NoAdviceFamily { kM2, kM2Board, kAuto };
inline constexpr int kBoardFeatures = 32;  // M2-board's, M5-board's and M9-board's board features
inline constexpr int kAutoEpochs = 30;     // auto's dev-best epoch was at most 20 in the 60-epoch table (table.cpp)
PairRecipe NoAdviceRecipe(NoAdviceFamily family, int seed, int threads, int epochs = 0);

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
