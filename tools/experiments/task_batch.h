// Whole corpus tasks for the commands: `blocks task` (one task, a record per move and an image
// per state) and `simulate --whole-tasks` (every task of a split, each of the 9 instruction sets).
#pragma once

#include <string>

namespace blocks::tools {

struct WholeTaskOptions {
  std::string models;  // "" for the recorded (gold) moves
  std::string protocol = "none";
  std::string split = "test";
  std::string data;
  std::string out;
  bool no_follow = false;
  bool allow_unfinished = false;  // agent::LoadOptions::allow_unfinished
  int jobs = 1;
};

// Runs every task of the split with every instruction set (9 runs per task), writes OUT/tasks.json
// (the summary and each run's per-move figures) and OUT/summary.json, and prints the per-move table.
// The batch (72 runs on test, about a minute) is written whole at the end: an interrupted run
// leaves no output and is run again.
void SimulateWholeTasks(const WholeTaskOptions& o);

}  // namespace blocks::tools
