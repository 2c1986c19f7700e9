// The table's work as a plan (tools/experiments/work_plan.h, `blocks table --plan` / `--step`) and the drivers
// that run one: GNU parallel (tools/drivers/parallel/run_plan.sh) and Slurm (tools/drivers/slurm/submit_plan.sh).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "cli_run.h"
#include "data_dir.h"
#include "experiments/work_plan.h"

namespace test_plan {

namespace fs = std::filesystem;
using blocks::testing::Blocks;
using blocks::testing::CliRun;
using blocks::testing::RunShell;
using blocks::tools::PlanStep;
using blocks::tools::WorkPlan;

fs::path Temp(const std::string& name) { return blocks::testing::FreshTemp("blocks_plan_", name); }
std::string DataFlag() { return " --data " + blocks::testing::DataDir().string(); }
std::string Source() { return BLOCKS_SOURCE_DIR; }

std::string ReadAll(const fs::path& f) {
  std::ifstream in(f, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

PlanStep S(const std::string& name, std::vector<std::string> depends, double cost, bool done = false) {
  return {name, std::move(depends), cost, done, {"run", name}};
}

// a -> c, b -> c -> d; e alone. Levels 0 0 1 2 0; chains: a 1+3+4, b 2+3+4, c 7, d 4, e 5.
WorkPlan Diamond() { return {"test", {S("a", {}, 1), S("b", {}, 2), S("c", {"a", "b"}, 3), S("d", {"c"}, 4), S("e", {}, 5)}, {"assemble"}}; }

TEST(WorkPlan, LevelsAndChainsFollowTheDependencies) {
  const WorkPlan p = Diamond();
  EXPECT_EQ(blocks::tools::PlanLevels(p), (std::vector<int>{0, 0, 1, 2, 0}));
  EXPECT_EQ(blocks::tools::ChainCosts(p), (std::vector<double>{8, 9, 7, 4, 5}));
  const auto j = blocks::tools::PlanJson(p);
  EXPECT_EQ(j["critical_path_core_seconds"], 9);
  EXPECT_EQ(j["total_core_seconds"], 15);
  // A done step costs nothing: the chain through it is its dependents'.
  WorkPlan done = p;
  done.steps[1].done = true;
  EXPECT_EQ(blocks::tools::ChainCosts(done), (std::vector<double>{8, 7, 7, 4, 5}));
  EXPECT_EQ(blocks::tools::PlanJson(done)["total_core_seconds"], 13);
}

TEST(WorkPlan, RefusesABrokenPlanNamingTheStep) {
  auto refused = [](WorkPlan p, const std::string& want) {
    try {
      blocks::tools::CheckPlan(p);
      ADD_FAILURE() << "accepted; wanted " << want;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(want), std::string::npos) << e.what();
    }
  };
  WorkPlan p = Diamond();
  p.steps.push_back(S("a", {}, 1));
  refused(p, "plan step 'a' is there twice");
  p = Diamond();
  p.steps[0].depends = {"c"};  // later, so a cycle could hide there
  refused(p, "plan step 'a' depends on 'c', which is not an earlier step");
  p = Diamond();
  p.steps[2].depends = {"zz"};
  refused(p, "depends on 'zz'");
  p = Diamond();
  p.steps[4].name = "e f";
  refused(p, "plan step 'e f': a name is");
  p = Diamond();
  p.steps[4].cost_core_seconds = std::nan("");
  refused(p, "plan step 'e' has a cost");
  p = Diamond();
  p.assemble.clear();
  refused(p, "no assembling command");
}

TEST(WorkPlan, TheFolderHoldsEveryFileTheDriversRead) {
  WorkPlan p = Diamond();
  p.steps[4].command = {"echo", "it's", "a b", "$HOME"};  // quoted for the shell
  const fs::path dir = Temp("folder") / "plan";
  blocks::tools::WritePlanFolder(p, dir);
  // By level, the longest chain first within one.
  EXPECT_EQ(ReadAll(dir / "level-00.txt"), "run b\nrun a\necho 'it'\\''s' 'a b' '$HOME'\n");
  EXPECT_EQ(ReadAll(dir / "level-01.txt"), "run c\n");
  EXPECT_EQ(ReadAll(dir / "level-02.txt"), "run d\n");
  EXPECT_EQ(ReadAll(dir / "steps.txt"), ReadAll(dir / "level-00.txt") + "run c\nrun d\n");
  EXPECT_EQ(RunShell("bash -c \"$(sed -n 3p " + (dir / "level-00.txt").string() + ")\"").output, "it's a b $HOME\n");
  const auto tsv = Lines(ReadAll(dir / "steps.tsv"));
  ASSERT_EQ(tsv.size(), 6u);
  EXPECT_EQ(tsv[0], "name\tlevel\tdepends\tcost_core_seconds\tcommand");
  EXPECT_EQ(tsv[3], "c\t1\ta,b\t3\trun c");
  EXPECT_EQ(tsv[1], "a\t0\t-\t1\trun a");
  EXPECT_EQ(ReadAll(dir / "assemble.txt"), "assemble\n");
  EXPECT_EQ(nlohmann::json::parse(ReadAll(dir / "plan.json")), blocks::tools::PlanJson(p));
  // Written again whole (a plan's folder), but not over a folder of something else.
  blocks::tools::WritePlanFolder(Diamond(), dir);
  EXPECT_EQ(ReadAll(dir / "level-00.txt"), "run b\nrun a\nrun e\n");
  const fs::path other = Temp("other");
  fs::create_directories(other);
  std::ofstream(other / "mine.txt") << "x";
  EXPECT_THROW(blocks::tools::WritePlanFolder(Diamond(), other), std::runtime_error);
  EXPECT_TRUE(fs::exists(other / "mine.txt"));
  fs::remove_all(dir.parent_path());
  fs::remove_all(other);
}

// The smoke recipe, some rows only: M5 reads the restrictive grounding model, M6 the corrective one
// and M2, M9 the squares' model (and auto advises M9's auto-advised rows); two levels.
const std::string kSmoke = " --seeds 1 --no-board --epochs 1 --grounding-steps 300 --threads 2 --rows M2 M5 M6 M9";

nlohmann::json PlanOf(const fs::path& out) { return nlohmann::json::parse(std::ifstream(out / "plan" / "plan.json")); }

TEST(TablePlan, ListsTheStepsWithTheirDependencies) {
  const fs::path out = Temp("list");
  CliRun r = Blocks("table --out " + out.string() + kSmoke + " --plan" + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("8 steps (0 done) in 2 levels"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out / "models")) << "a plan trains nothing";
  const auto plan = PlanOf(out);
  EXPECT_EQ(plan["format"], "blocks-plan/1");
  EXPECT_EQ(plan["job"], "table");
  std::map<std::string, std::vector<std::string>> depends;
  for (const auto& s : plan["steps"]) {
    depends[s["name"]] = s["depends"].get<std::vector<std::string>>();
    // Each step is this table's command, absolute, with --step NAME.
    const auto argv = s["command"].get<std::vector<std::string>>();
    ASSERT_GE(argv.size(), 4u);
    EXPECT_TRUE(fs::path(argv[0]).is_absolute()) << argv[0];
    EXPECT_EQ(argv[1], "table");
    EXPECT_EQ(argv[argv.size() - 2], "--step");
    EXPECT_EQ(argv.back(), s["name"]);
    EXPECT_GT(s["cost_core_seconds"].get<double>(), 0) << s.dump();
    EXPECT_FALSE(s["done"].get<bool>());
  }
  const std::map<std::string, std::vector<std::string>> want = {
      {"grounding-restrictive", {}}, {"grounding-squares", {}},       {"grounding-corrective", {}},
      {"m2-seed1", {}},              {"m5-seed1", {"grounding-restrictive"}}, {"m6-seed1", {"grounding-corrective", "m2-seed1"}},
      {"m9-seed1", {"grounding-squares"}}, {"auto-seed1", {}}};  // (auto advises M9's auto-advised rows)
  EXPECT_EQ(depends, want);
  const auto assemble = plan["assemble"].get<std::vector<std::string>>();
  EXPECT_EQ(assemble.back(), "--no-train");
  EXPECT_EQ(std::count(assemble.begin(), assemble.end(), "--rows"), 1);
  EXPECT_EQ(Lines(ReadAll(out / "plan" / "steps.txt")).size(), 8u);
  // A step's dependencies must be done; an unknown step is named with the ones there are.
  r = Blocks("table --out " + out.string() + kSmoke + " --step m6-seed1" + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--step m6-seed1 reads grounding-corrective, which is not trained yet"), std::string::npos) << r.output;
  r = Blocks("table --out " + out.string() + kSmoke + " --step m4-seed1" + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--step m4-seed1: not a step of this table (with these options its steps are: grounding-restrictive "),
            std::string::npos)
      << r.output;
  r = Blocks("table --out " + out.string() + kSmoke + " --step m2-seed1 --plan" + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--plan and --step m2-seed1: one or the other"), std::string::npos) << r.output;
  // A step typed with other options than the folder's plan (here --epochs 2) would retrain a
  // finished step in place under another recipe: refused, with both commands.
  std::string other = kSmoke;
  other.replace(other.find("--epochs 1"), 10, "--epochs 2");
  r = Blocks("table --out " + out.string() + other + " --step m2-seed1" + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("plan.json was written for other options (its command: "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("--epochs 2 --grounding-steps 300 --step m2-seed1); run the plan's own command"), std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(out / "models" / "m2-seed1"));
  // An empty --step (a driver's unset variable) is not "no --step", which would train everything.
  r = Blocks("table --out " + out.string() + kSmoke + " --step ''" + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--step: an empty name"), std::string::npos) << r.output;
  // A line break in a path would cut the plan's one-command lines in two.
  const fs::path broken = out.string() + "\nx";
  r = Blocks("table --out '" + out.string() + "\nx'" + kSmoke + " --plan" + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("holds a line break, tab or other control character"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(broken / "plan"));
  fs::remove_all(broken);
  r = Blocks("table --out " + out.string() + kSmoke + " --step m2-seed1 --no-train" + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_FALSE(fs::exists(out / "models" / "m2-seed1" / "train_log.jsonl"));
  fs::remove_all(out);
}

// The acceptance test of the GNU parallel driver: the plan run two steps at a time gives the very
// bytes of the single-machine table of the same recipe.
TEST(TablePlan, GnuParallelReproducesTheSingleMachineTableByteForByte) {
  const fs::path one = Temp("one_machine");
  CliRun r = Blocks("table --out " + one.string() + kSmoke + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  const fs::path spread = Temp("parallel");
  r = Blocks("table --out " + spread.string() + kSmoke + " --plan" + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  r = RunShell("bash " + Source() + "/tools/drivers/parallel/run_plan.sh " + (spread / "plan").string() + " --jobs 2");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("run_plan.sh: level-01: 3 step(s)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("step m9-seed1 done"), std::string::npos) << r.output;
  // Each step's share done and ETA are its own, not the whole plan's (which no one step's process
  // finishes): every one of the 8 ends at 100%.
  size_t whole = 0;
  for (size_t at = r.output.find("100% done"); at != std::string::npos; at = r.output.find("100% done", at + 1)) ++whole;
  EXPECT_GE(whole, 8u) << r.output;
  for (const char* file : {"tables_rows.md", "table1_rows.json"}) {
    const std::string a = ReadAll(one / file), b = ReadAll(spread / file);
    EXPECT_FALSE(a.empty()) << file;
    EXPECT_EQ(a, b) << file << " differs between " << one << " and " << spread;
  }
  // Again: every step is done (each returns at once), the same table.
  const std::string before = ReadAll(spread / "tables_rows.md");
  r = RunShell("bash " + Source() + "/tools/drivers/parallel/run_plan.sh " + (spread / "plan").string() + " --jobs 2");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(r.output.find(": training"), std::string::npos) << r.output;
  EXPECT_EQ(ReadAll(spread / "tables_rows.md"), before);
  // A file the tables read from a finished pair, deleted or cut after training: its step is not
  // "cached" (every level would pass and only the assembling fail, at every rerun) but refused,
  // naming the file and the remedy.
  const fs::path m5_copy = spread / "models" / "m5-seed1" / "restrictive.blkm";
  fs::rename(m5_copy, spread / "away.blkm");
  r = Blocks("table --out " + spread.string() + kSmoke + " --step m5-seed1" + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(m5_copy.string() + ": cannot open"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("move that folder away to retrain it"), std::string::npos) << r.output;
  fs::rename(spread / "away.blkm", m5_copy);
  const fs::path m6_copy = spread / "models" / "m6-seed1" / "corrective.blkm";
  fs::resize_file(m6_copy, fs::file_size(m6_copy) / 2);
  r = RunShell("bash " + Source() + "/tools/drivers/parallel/run_plan.sh " + (spread / "plan").string() + " --jobs 2");
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(m6_copy.string() + ": "), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("run_plan.sh: assembling"), std::string::npos) << r.output;
  EXPECT_EQ(ReadAll(spread / "tables_rows.md"), before);
  fs::remove_all(one);
  fs::remove_all(spread);
}

// The driver refuses what it cannot run whole, before any step runs: no plan folder given, a
// folder whose level files were cut or edited, options GNU parallel does not take. --dry-run
// prints the assembling command instead of running it.
TEST(TablePlan, GnuParallelRefusesABrokenPlanOrOptionsBeforeAnyStep) {
  const fs::path dir = Temp("driver");
  WorkPlan p{"test", {S("a", {}, 1), S("b", {"a"}, 1)}, {"touch", (dir / "assembled").string()}};
  p.steps[0].command = {"touch", (dir / "a_ran").string()};
  p.steps[1].command = {"touch", (dir / "b_ran").string()};
  blocks::tools::WritePlanFolder(p, dir / "plan");
  const std::string driver = "bash " + Source() + "/tools/drivers/parallel/run_plan.sh ";
  CliRun r = RunShell(driver);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("usage: run_plan.sh PLAN_DIR"), std::string::npos) << r.output;
  r = RunShell(driver + (dir / "plan").string() + " --jobs abc");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("GNU parallel refuses the options '--jobs abc'"), std::string::npos) << r.output;
  r = RunShell(driver + (dir / "plan").string() + " --jobs 2 --dry-run");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("touch " + (dir / "assembled").string()), std::string::npos) << r.output;
  std::ofstream(dir / "plan" / "level-01.txt", std::ios::trunc) << "";  // cut at a line boundary
  r = RunShell(driver + (dir / "plan").string() + " --jobs 2");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("not a whole plan"), std::string::npos) << r.output;
  for (const char* f : {"a_ran", "b_ran", "assembled"}) EXPECT_FALSE(fs::exists(dir / f)) << f << " ran";
  fs::remove_all(dir);
}

// GNU parallel takes a dry run under several spellings (--dry-run, --dryrun, --dr, abbreviations
// such as --dry, and from $PARALLEL): each is a dry run of the whole plan, the assembling included.
TEST(TablePlan, EverySpellingOfADryRunRunsNoStepAndNoAssembling) {
  const fs::path dir = Temp("dry");
  WorkPlan p{"test", {S("a", {}, 1)}, {"touch", (dir / "assembled").string()}};
  p.steps[0].command = {"touch", (dir / "a_ran").string()};
  blocks::tools::WritePlanFolder(p, dir / "plan");
  const std::string driver = "bash " + Source() + "/tools/drivers/parallel/run_plan.sh " + (dir / "plan").string();
  for (const std::string& run : {driver + " --dryrun", driver + " --dr", driver + " --jobs 2 --dry", driver + " --dry-run",
                                "PARALLEL=--dry-run " + driver}) {
    const CliRun r = RunShell(run);
    EXPECT_EQ(r.code, 0) << run << "\n" << r.output;
    EXPECT_NE(r.output.find("touch " + (dir / "assembled").string()), std::string::npos) << run << "\n" << r.output;
    for (const char* f : {"a_ran", "assembled"}) EXPECT_FALSE(fs::exists(dir / f)) << run << ": " << f << " ran";
    fs::remove(dir / "a_ran");
    fs::remove(dir / "assembled");
  }
  // Not a dry run (-v prints each command too): every step and the assembling run.
  const CliRun r = RunShell(driver + " -v");
  EXPECT_EQ(r.code, 0) << r.output;
  for (const char* f : {"a_ran", "assembled"}) EXPECT_TRUE(fs::exists(dir / f)) << f << " did not run";
  fs::remove_all(dir);
}

TEST(TablePlan, GnuParallelStopsAtAFailedStep) {
  const fs::path dir = Temp("fail");
  WorkPlan p{"test", {S("a", {}, 1), S("b", {"a"}, 1)}, {"touch", (dir / "assembled").string()}};
  p.steps[0].command = {"false"};
  p.steps[1].command = {"touch", (dir / "b_ran").string()};
  blocks::tools::WritePlanFolder(p, dir / "plan");
  const CliRun r = RunShell("bash " + Source() + "/tools/drivers/parallel/run_plan.sh " + (dir / "plan").string() + " --jobs 2");
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_FALSE(fs::exists(dir / "b_ran")) << "a step ran before the step it depends on succeeded";
  EXPECT_FALSE(fs::exists(dir / "assembled"));
  EXPECT_NE(RunShell("bash " + Source() + "/tools/drivers/parallel/run_plan.sh " + dir.string()).output.find("no plan there"), std::string::npos);
  fs::remove_all(dir);
}

// Slurm: the jobs submit_plan.sh submits (a stand-in sbatch on PATH records them) carry the plan's
// dependency graph, the steps' commands and the options given.
TEST(TablePlan, SlurmJobsCarryThePlansDependencies) {
  const fs::path dir = Temp("slurm");
  const fs::path out = dir / "table";
  CliRun r = Blocks("table --out " + out.string() + kSmoke + " --plan" + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  fs::create_directories(dir / "bin");
  const fs::path log = dir / "sbatch.log";
  {
    // One line per call: its arguments separated by \x1f; job ids from 501, printed as "id;cluster".
    std::ofstream fake(dir / "bin" / "sbatch");
    fake << "#!/bin/bash\nn=$(( $(cat " << log << " 2>/dev/null | wc -l) + 501 ))\n"
         << "(IFS=$'\\x1f'; echo \"$*\") >> " << log << "\necho \"$n;cluster\"\n";
  }
  fs::permissions(dir / "bin" / "sbatch", fs::perms::owner_all);
  EXPECT_EQ(RunShell("bash -n " + Source() + "/tools/drivers/slurm/submit_plan.sh").code, 0);
  r = RunShell("PATH=" + (dir / "bin").string() + ":$PATH bash " + Source() + "/tools/drivers/slurm/submit_plan.sh " +
               (out / "plan").string() + " --cpus-per-task=2 '--output=logs/%x %j.out'");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto plan = PlanOf(out);
  const auto calls = Lines(ReadAll(log));
  ASSERT_EQ(calls.size(), plan["steps"].size() + 1) << r.output;
  std::map<std::string, std::string> id_of;  // step -> job id
  std::map<std::string, std::string> name_of;
  const auto tsv = Lines(ReadAll(out / "plan" / "steps.tsv"));
  for (size_t i = 0; i < calls.size(); ++i) {
    std::vector<std::string> args;
    std::istringstream in(calls[i]);
    for (std::string a; std::getline(in, a, '\x1f');) args.push_back(a);
    std::string name, dependency, wrap;
    std::set<std::string> rest;
    for (const std::string& a : args) {
      if (a.rfind("--job-name=", 0) == 0) name = a.substr(11);
      else if (a.rfind("--dependency=", 0) == 0) dependency = a.substr(13);
      else if (a.rfind("--wrap=", 0) == 0) wrap = a.substr(7);
      else rest.insert(a);
    }
    EXPECT_TRUE(rest.count("--parsable") && rest.count("--cpus-per-task=2") && rest.count("--output=logs/%x %j.out")) << calls[i];
    const std::string id = std::to_string(501 + i);
    EXPECT_NE(r.output.find(name + " " + id + "\n"), std::string::npos) << r.output;
    std::set<std::string> after;  // the step names behind afterok:ID:ID
    if (!dependency.empty()) {
      ASSERT_EQ(dependency.rfind("afterok:", 0), 0u) << calls[i];
      std::istringstream ids(dependency.substr(8));
      for (std::string d; std::getline(ids, d, ':');) after.insert(name_of.at(d));
      EXPECT_TRUE(rest.count("--kill-on-invalid-dep=yes")) << calls[i];
    }
    if (i + 1 < calls.size()) {
      const auto& step = plan["steps"][i];
      ASSERT_EQ(name, step["name"]) << calls[i];
      const auto depends = step["depends"].get<std::vector<std::string>>();
      EXPECT_EQ(after, std::set<std::string>(depends.begin(), depends.end())) << name;
      EXPECT_EQ(wrap, tsv[i + 1].substr(tsv[i + 1].rfind('\t') + 1)) << name;
      EXPECT_EQ(wrap, blocks::tools::ShellCommand(step["command"].get<std::vector<std::string>>()));
    } else {
      EXPECT_EQ(name, "assemble");
      EXPECT_EQ(after.size(), plan["steps"].size()) << "the assembling job waits for every step";
      EXPECT_EQ(wrap + "\n", ReadAll(out / "plan" / "assemble.txt"));
    }
    id_of[name] = id;
    name_of[id] = name;
  }
  fs::remove_all(dir);
}

// A real Slurm on this machine (tests/tools/drivers/slurm_local.sh: munged, slurmctld, slurmd as root): the
// submitted plan's table equals the single-machine one. Needs root and Debian's slurm-wlm and munge
// (CI installs them); elsewhere skipped, saying why.
TEST(TablePlan, SlurmOnOneNodeReproducesTheSingleMachineTable) {
  if (geteuid() != 0) GTEST_SKIP() << "a test Slurm cluster runs its daemons as root";
  for (const char* program : {"munged", "slurmctld", "slurmd", "sbatch", "squeue"})
    if (RunShell(std::string("command -v ") + program).code != 0) GTEST_SKIP() << program << " is not installed (slurm-wlm, munge)";
  // M6 reads M2 and the corrective grounding model: two chains into one step.
  const std::string recipe = " --seeds 1 --no-board --epochs 1 --grounding-steps 300 --threads 2 --rows M2 M6";
  const fs::path dir = Temp("slurm_cluster");
  const fs::path one = dir / "one_machine", spread = dir / "slurm";
  CliRun r = Blocks("table --out " + one.string() + recipe + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  r = Blocks("table --out " + spread.string() + recipe + " --plan" + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  const std::string local = "bash " + Source() + "/tests/tools/drivers/slurm_local.sh ";
  r = RunShell(local + "start " + (dir / "cluster").string());
  struct Stop {
    std::string command;
    ~Stop() { RunShell(command); }
  } stop{local + "stop " + (dir / "cluster").string()};
  ASSERT_EQ(r.code, 0) << r.output;
  const std::string env = "SLURM_CONF=" + (dir / "cluster" / "slurm.conf").string() + " ";
  fs::create_directories(dir / "logs");
  r = RunShell(env + "bash " + Source() + "/tools/drivers/slurm/submit_plan.sh " + (spread / "plan").string() + " --output=" +
               (dir / "logs").string() + "/%x-%j.out");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(Lines(r.output).size(), 4u) << r.output;  // three steps and the assembling job
  // Until no job is left (done, or cancelled behind a failed one).
  for (int i = 0; i < blocks::testing::kWaitSeconds && !RunShell(env + "squeue -h").output.empty(); ++i) sleep(1);
  const std::string logs = RunShell("tail -n 5 " + (dir / "logs").string() + "/*").output;
  for (const char* file : {"tables_rows.md", "table1_rows.json"}) {
    const std::string a = ReadAll(one / file), b = ReadAll(spread / file);
    EXPECT_FALSE(a.empty()) << file;
    EXPECT_EQ(a, b) << file << " differs; the jobs' logs:\n" << logs;
  }
  RunShell(std::exchange(stop.command, "true"));
  fs::remove_all(dir);
}

}  // namespace test_plan
