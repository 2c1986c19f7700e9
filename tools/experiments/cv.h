// `blocks cv`: task-level cross-validation, a second and larger evaluation beside the standard
// split. The blank corpus's tasks of train, dev and test are pooled (40 tasks, 3,573
// instructions) and dealt into folds by task; for each fold a pair is trained on the other tasks
// (a dev set carved from them by task chooses its epoch) and scores the held-out fold. The
// out-of-fold errors of every instruction give each row's figures with 95% intervals (moves
// resampled, seeds averaged within a draw), and the paired differences between rows.
//
// The folds (learn::DealFolds over the pooled tasks in file order, train's then dev's then
// test's) are fixed by --folds alone, so a rerun or another machine deals the same folds. DIR/models/foldsF-foldK.json records them
// and a resume refuses a folder dealt otherwise.
//
// Files: DIR/cv.json (pooled rows, per-fold figures), DIR/cv.md, models in
// DIR/models/foldsF-foldK-FAMILY-seedS, the test ledger in DIR/models/ (the held-out folds hold
// the test split's tasks, so every run reads test: it is recorded, and counted per recipe).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "blocks/learn/data.h"

namespace blocks::tools {

struct CvOptions {
  std::filesystem::path out;
  std::string data;
  int folds = 5;
  int seeds = 1;
  int threads = 2;
  std::vector<std::string> rows = {"M2", "M2-board", "auto"};  // of kCvRows
  bool train = true;  // false: assemble what is trained, refuse to train
  int epochs = 0;     // smoke tests: every pair trains this many epochs (not the recipe)
  // With 2 or more seeds: the auto row's seeds of each fold also as one ensemble (ModelSet::LoadEnsemble,
  // geometric-median readout), reported as the row "auto xS" beside it, with its paired difference.
  bool ensemble = false;
  // The work as a plan for another engine (tools/experiments/work_plan.h, as the table's): `plan` writes
  // DIR/plan/ and trains nothing; `step` trains that one pair (a fold's row and seed; the steps
  // depend on nothing) and assembles nothing; `--no-train` then assembles.
  bool plan = false;
  std::string step;
};

inline const std::vector<std::string> kCvRows = {"M2", "M2-board", "auto"};


// Trains what is not cached (each step resumable), then writes DIR/cv.json and DIR/cv.md.
// Throws std::invalid_argument on --plan with --step, --step with --no-train, or a step that is
// not this run's (naming its steps).
void RunCv(const CvOptions& options);

}  // namespace blocks::tools
