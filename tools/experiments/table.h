// `blocks table`: the paper's Tables 1 and 2 from nothing. Trains every model the rows need that
// DIR/models/ does not hold yet (each step resumable), evaluates every row on test with the
// epochs chosen on dev, and writes DIR/table1.json, DIR/table2.json and DIR/tables.md with the
// paper's number beside ours.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace blocks::tools {

struct TableOptions {
  std::filesystem::path out;
  std::string data;
  int seeds = 3;
  int threads = 2;
  bool board = true;  // the board-aware variants (M2-board, M5-board)
  bool train = true;  // false: evaluate what is cached, refuse to train
  // Smoke tests only (the numbers are then not the recipe's): every pair and classifier trains
  // this many epochs, every grounding model this many steps; 0 = the recipe.
  int epochs = 0;
  int grounding_steps = 0;
  // Only these rows of Table 1 (e.g. {"M2", "auto"}) and "A" for Table 2, training only the models
  // they need, written to DIR/table1_rows.json, DIR/table2_rows.json and DIR/tables_rows.md (a whole
  // table's files stay). Empty: both tables, every row.
  std::vector<std::string> rows;
  // The work as a plan for another engine (tools/experiments/work_plan.h): `plan` writes DIR/plan/ and trains
  // nothing; `step` trains that one step of the plan (its dependencies done) and evaluates nothing.
  bool plan = false;
  std::string step;
};

void RunTable(const TableOptions& options);

// The command line of `blocks table` with these options (absolute paths), without --plan, --step
// and --no-train: what each step of the plan and its assembling command run (tools/experiments/table_plan.cpp).
std::vector<std::string> TableCommand(const TableOptions& options);

}  // namespace blocks::tools
