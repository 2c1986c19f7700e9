// `blocks table --out DIR [--seeds 3]`: the paper's Tables 1 and 2 (tools/experiments/table.h).
#include "cli/commands.h"
#include "experiments/table.h"

namespace blocks::tools {

void RegisterTable(CLI::App* app) {
  auto* cmd = app->add_subcommand("table", "Tables 1 and 2 of the paper: trains what is not cached, evaluates every row on test");
  auto o = std::make_shared<TableOptions>();
  auto* out = cmd->add_option("--out", o->out, "Output directory (models/ is the cache; table1.json, table2.json, tables.md)");
  out->required();
  cmd->add_option("--data", o->data, "Data directory");
  cmd->add_option("--seeds", o->seeds, "Seeds per model")->check(CLI::Range(1, 10));
  cmd->add_option("--threads", o->threads, "Threads (2: source and target models train concurrently)")->check(CLI::Range(1, 64));
  cmd->add_flag("!--no-board", o->board, "Leave out the board-aware variants (M2-board, M5-board)");
  cmd->add_flag("!--no-train", o->train, "Evaluate only what is cached; fail if a model is missing");
  cmd->add_option("--rows", o->rows, "Only these rows: of Table 1 (M2 M4 M5 M6 M7 M8 M9 auto) and A for Table 2 (A1-A3)")
      ->check(CLI::IsMember({"M2", "M4", "M5", "M6", "M7", "M8", "M9", "auto", "A"}));
  // 0 would have meant "the recipe" (TableOptions' default) without a word: a model of 0 epochs has
  // nothing to evaluate, and leaving the option out is how to ask for the recipe.
  cmd->add_option("--epochs", o->epochs, "Smoke tests: every model trains this many epochs, at least 1 (not the recipe; "
                                         "leave it out for each recipe's own)")
      ->check(NumberAtLeast(1, false, "at least 1 (leave --epochs out for each recipe's own epochs)"));
  cmd->add_option("--grounding-steps", o->grounding_steps, "Smoke tests: every grounding model trains this many steps, at least 1")
      ->check(NumberAtLeast(1, false, "at least 1 (leave --grounding-steps out for each recipe's own steps)"));
  cmd->add_flag("--plan", o->plan,
                 "Write the training steps with their dependencies to DIR/plan/ (for tools/drivers/); train nothing");
  cmd->add_option("--step", o->step, "Train only this step of the plan (its dependencies trained), evaluate nothing")
      ->check(NonEmptyName());
  cmd->callback([o] { RunTable(*o); });
}

}  // namespace blocks::tools
