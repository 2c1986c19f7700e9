// `blocks cv --out DIR [--folds 5] [--rows M2 M2-board auto] [--seeds S]`: task-level
// cross-validation (tools/experiments/cv.h).
#include "cli/commands.h"
#include "experiments/cv.h"

namespace blocks::tools {

void RegisterCv(CLI::App* app) {
  auto* cmd = app->add_subcommand("cv", "Task-level cross-validation over the pooled train, dev and test tasks: out-of-fold errors with intervals");
  auto o = std::make_shared<CvOptions>();
  cmd->add_option("--out", o->out, "Output directory (models/ is the cache; cv.json, cv.md)")->required();
  cmd->add_option("--data", o->data, "Data directory");
  cmd->add_option("--folds", o->folds, "Folds, dealt by task")->check(CLI::Range(2, 40));
  cmd->add_option("--rows", o->rows, "Rows: M2 (faithful), M2-board, auto")->check(CLI::IsMember(kCvRows));
  cmd->add_option("--seeds", o->seeds, "Seeds per model")->check(CLI::Range(1, 10));
  cmd->add_option("--threads", o->threads, "Threads (2: source and target models train concurrently)")->check(CLI::Range(1, 64));
  cmd->add_flag("!--no-train", o->train, "Assemble only what is trained; fail if a model is missing");
  cmd->add_option("--epochs", o->epochs, "Smoke tests: every pair trains this many epochs, at least 1 (not the recipe; leave it out for each recipe's own)")
      ->check(NumberAtLeast(1, false, "at least 1 (leave --epochs out for each recipe's own epochs)"));
  cmd->add_flag("--ensemble", o->ensemble,
                "With --seeds 2 or more: also each fold's auto seeds as one ensemble (the row 'auto xS', geometric-median readout)");
  cmd->add_flag("--plan", o->plan, "Write the training steps to DIR/plan/ (for tools/drivers/); train nothing");
  cmd->add_option("--step", o->step, "Train only this step of the plan (a fold's pair), assemble nothing")
      ->check(NonEmptyName());
  cmd->callback([o] { RunCv(*o); });
}

}  // namespace blocks::tools
