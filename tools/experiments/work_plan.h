// A job's work as a plan another engine runs: named steps, each a command of this program with the
// steps it depends on and an estimated cost. `blocks table --plan` writes one (its models), and a
// driver (tools/drivers/) runs the steps on one machine or several, each step as
// `blocks table --step NAME`, then the plan's assembling command. Every command that splits its
// work this way builds a WorkPlan and writes it with WritePlanFolder, so one set of drivers runs
// them all.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace blocks::tools {

struct PlanStep {
  std::string name;                  // letters, digits, '-', '_', '.' (a file and job name)
  std::vector<std::string> depends;  // steps that must be done first (earlier in the plan)
  double cost_core_seconds = 0;      // estimate on the reference machine; only ratios matter
  bool done = false;                 // already done when planned (its command then returns at once)
  std::vector<std::string> command;  // argv; absolute paths, so it runs from any directory
};

struct WorkPlan {
  std::string job;                    // "table", ...
  std::vector<PlanStep> steps;        // in an order where every step follows its dependencies
  std::vector<std::string> assemble;  // argv run once every step is done
};

// Throws std::invalid_argument naming the step when a name is empty, repeated or has other
// characters than the ones above, or a dependency is not an earlier step.
void CheckPlan(const WorkPlan& plan);

// Per step, its level: 0 without dependencies, else one more than its dependencies' highest. A
// level's steps may all run at once once the levels before it are done.
std::vector<int> PlanLevels(const WorkPlan& plan);

// Per step, the cost of the longest chain of steps not yet done that starts with it (itself
// included; a done step costs 0). The largest is the plan's critical path: no number of machines
// finishes sooner.
std::vector<double> ChainCosts(const WorkPlan& plan);

// One argument quoted for a POSIX shell (as is when it needs no quoting).
std::string ShellQuote(const std::string& arg);
std::string ShellCommand(const std::vector<std::string>& argv);

// The plan as JSON: {"format": "blocks-plan/1", "job", "steps": [{"name", "depends", "level",
// "cost_core_seconds", "chain_core_seconds", "done", "command"}], "assemble",
// "critical_path_core_seconds", "total_core_seconds"} (costs of the steps not done).
nlohmann::json PlanJson(const WorkPlan& plan);

// Writes the folder `dir` whole (WriteFolderAtomically): plan.json; steps.txt, every step's shell
// command, one a line, by level and within a level the longest chain first; level-00.txt, ... the
// same per level (GNU parallel reads one at a time); steps.tsv, a header line then "name, level,
// depends (comma-separated, '-' for none), cost_core_seconds, command" tab-separated in plan
// order (Slurm); assemble.txt, the assembling command. An existing `dir` must be a plan's folder.
void WritePlanFolder(const WorkPlan& plan, const std::filesystem::path& dir);

// Writes the folder (WritePlanFolder) and prints what it holds: the steps (done), their levels, the
// training left and the longest chain, and how to run it.
void WritePlanAndSay(const WorkPlan& plan, const std::filesystem::path& dir);

// --plan and --step NAME of a command that splits its work: one or the other, and a step trains.
// Throws std::invalid_argument naming the flags.
void CheckPlanFlags(bool plan, const std::string& step, bool train);

// The step `name` of `plan`; throws std::invalid_argument naming it and listing the plan's steps
// ("--step NAME: not a step of this WHAT (with these options its steps are: ...)").
const PlanStep& FindStep(const WorkPlan& plan, const std::string& name, const std::string& what);

// --step NAME of `plan` (this run's) beside the plan folder `dir` that --plan wrote (DIR/plan/): the
// folder's command for the step must be this run's, the program's path aside, so that a step typed
// with other options (another --epochs) does not retrain a finished step of the plan in place
// under another recipe. Throws std::invalid_argument naming the file and both commands, or the
// file when it is not a plan; no plan there: nothing to check.
void CheckStepAgainstPlanFolder(const WorkPlan& plan, const std::string& step, const std::filesystem::path& dir);

// This program's absolute path (/proc/self/exe), for the commands a plan holds.
std::filesystem::path SelfExecutable();

}  // namespace blocks::tools
