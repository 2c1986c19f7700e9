#include "experiments/work_plan.h"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <map>
#include <numeric>
#include <stdexcept>

#include "blocks/learn/model_io.h"
#include "common/files.h"
#include "common/progress.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

bool NameChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' || c == '_' || c == '.';
}

// Index of each step's dependencies (CheckPlan has run).
std::vector<std::vector<size_t>> DependencyIndices(const WorkPlan& plan) {
  std::map<std::string, size_t> index;
  for (size_t i = 0; i < plan.steps.size(); ++i) index[plan.steps[i].name] = i;
  std::vector<std::vector<size_t>> deps(plan.steps.size());
  for (size_t i = 0; i < plan.steps.size(); ++i)
    for (const std::string& d : plan.steps[i].depends) deps[i].push_back(index.at(d));
  return deps;
}

double RemainingCost(const PlanStep& s) { return s.done ? 0.0 : s.cost_core_seconds; }

}  // namespace

void CheckPlan(const WorkPlan& plan) {
  std::map<std::string, size_t> seen;
  for (size_t i = 0; i < plan.steps.size(); ++i) {
    const PlanStep& s = plan.steps[i];
    if (s.name.empty() || s.name[0] == '.' || s.name[0] == '-' || !std::all_of(s.name.begin(), s.name.end(), NameChar))
      throw std::invalid_argument("plan step '" + s.name + "': a name is letters, digits, '-', '_' and '.', not first '-' or '.'");
    if (!seen.emplace(s.name, i).second) throw std::invalid_argument("plan step '" + s.name + "' is there twice");
    if (s.command.empty()) throw std::invalid_argument("plan step '" + s.name + "' has no command");
    if (!(s.cost_core_seconds >= 0)) throw std::invalid_argument("plan step '" + s.name + "' has a cost that is not a number >= 0");
    for (const std::string& d : s.depends)
      if (!seen.count(d) || d == s.name)
        throw std::invalid_argument("plan step '" + s.name + "' depends on '" + d + "', which is not an earlier step");
  }
  if (plan.assemble.empty()) throw std::invalid_argument("plan of " + plan.job + " has no assembling command");
}

std::vector<int> PlanLevels(const WorkPlan& plan) {
  CheckPlan(plan);
  const auto deps = DependencyIndices(plan);
  std::vector<int> level(plan.steps.size(), 0);
  for (size_t i = 0; i < plan.steps.size(); ++i)
    for (const size_t d : deps[i]) level[i] = std::max(level[i], level[d] + 1);  // d < i
  return level;
}

std::vector<double> ChainCosts(const WorkPlan& plan) {
  CheckPlan(plan);
  const auto deps = DependencyIndices(plan);
  std::vector<double> chain(plan.steps.size(), 0);
  // Dependents come later in the plan: from the end, a step's chain is its cost and its longest
  // dependent's chain.
  for (size_t i = plan.steps.size(); i-- > 0;) chain[i] += RemainingCost(plan.steps[i]);
  for (size_t i = plan.steps.size(); i-- > 0;)
    for (const size_t d : deps[i]) chain[d] = std::max(chain[d], RemainingCost(plan.steps[d]) + chain[i]);
  return chain;
}

std::string ShellQuote(const std::string& arg) {
  const bool plain = !arg.empty() && std::all_of(arg.begin(), arg.end(), [](char c) {
    return NameChar(c) || c == '/' || c == '=' || c == ':' || c == ',' || c == '+' || c == '@';
  });
  if (plain) return arg;
  std::string q = "'";
  for (const char c : arg) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string ShellCommand(const std::vector<std::string>& argv) {
  std::string line;
  for (const std::string& a : argv) line += (line.empty() ? "" : " ") + ShellQuote(a);
  return line;
}

json PlanJson(const WorkPlan& plan) {
  const std::vector<int> level = PlanLevels(plan);
  const std::vector<double> chain = ChainCosts(plan);
  json steps = json::array();
  double total = 0;
  for (size_t i = 0; i < plan.steps.size(); ++i) {
    const PlanStep& s = plan.steps[i];
    total += RemainingCost(s);
    steps.push_back({{"name", s.name},
                     {"depends", s.depends},
                     {"level", level[i]},
                     {"cost_core_seconds", s.cost_core_seconds},
                     {"chain_core_seconds", chain[i]},
                     {"done", s.done},
                     {"command", s.command}});
  }
  const double critical = chain.empty() ? 0.0 : *std::max_element(chain.begin(), chain.end());
  return {{"format", "blocks-plan/1"},       {"job", plan.job},
          {"steps", steps},                  {"assemble", plan.assemble},
          {"critical_path_core_seconds", critical}, {"total_core_seconds", total}};
}

namespace {

// The plan's files hold a command a line and steps.tsv's fields are split at tabs (GNU parallel, the
// Slurm script): a line break, tab or other control character in an argument (a --out path) would
// cut a command in two.
void CheckOneLine(const std::vector<std::string>& argv, const std::string& what) {
  for (const std::string& a : argv)
    if (std::any_of(a.begin(), a.end(), [](char c) { return static_cast<unsigned char>(c) < 0x20 || c == 0x7f; }))
      throw std::invalid_argument(what + ": the argument '" + a + "' holds a line break, tab or other control character, "
                                  "which a plan's files (a command a line) cannot carry; choose paths without one");
}

}  // namespace

void WritePlanFolder(const WorkPlan& plan, const fs::path& dir) {
  const json j = PlanJson(plan);  // checks the plan
  for (const PlanStep& s : plan.steps) CheckOneLine(s.command, "plan step '" + s.name + "'");
  CheckOneLine(plan.assemble, "the plan's assembling command");
  const std::vector<int> level = PlanLevels(plan);
  const std::vector<double> chain = ChainCosts(plan);
  // By level, within one the longest chain first (GNU parallel starts jobs in input order).
  std::vector<size_t> order(plan.steps.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return level[a] != level[b] ? level[a] < level[b] : chain[a] > chain[b];
  });
  std::string all;
  std::map<int, std::string> by_level;
  for (const size_t i : order) {
    const std::string line = ShellCommand(plan.steps[i].command) + "\n";
    all += line;
    by_level[level[i]] += line;
  }
  std::string tsv = "name\tlevel\tdepends\tcost_core_seconds\tcommand\n";
  for (size_t i = 0; i < plan.steps.size(); ++i) {
    const PlanStep& s = plan.steps[i];
    std::string depends;
    for (const std::string& d : s.depends) depends += (depends.empty() ? "" : ",") + d;
    char cost[32];
    std::snprintf(cost, sizeof cost, "%.0f", s.cost_core_seconds);
    tsv += s.name + "\t" + std::to_string(level[i]) + "\t" + (depends.empty() ? "-" : depends) + "\t" + cost + "\t" +
           ShellCommand(s.command) + "\n";
  }
  WriteFolderAtomically(dir, "plan.json", [&](const fs::path& tmp) {
    learn::WriteFileAtomic(tmp / "plan.json", j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
    learn::WriteFileAtomic(tmp / "steps.txt", all);
    learn::WriteFileAtomic(tmp / "steps.tsv", tsv);
    learn::WriteFileAtomic(tmp / "assemble.txt", ShellCommand(plan.assemble) + "\n");
    for (const auto& [k, lines] : by_level) {
      char name[32];
      std::snprintf(name, sizeof name, "level-%02d.txt", k);
      learn::WriteFileAtomic(tmp / name, lines);
    }
  });
}

fs::path SelfExecutable() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw std::runtime_error("cannot find this program's path (/proc/self/exe): " + ec.message());
  return self;
}

void WritePlanAndSay(const WorkPlan& plan, const fs::path& dir) {
  WritePlanFolder(plan, dir);
  const nlohmann::json j = PlanJson(plan);
  size_t done = 0;
  int levels = 0;
  for (const auto& s : j["steps"]) {
    done += s["done"].get<bool>();
    levels = std::max(levels, s["level"].get<int>() + 1);
  }
  std::printf("wrote %s/plan.json, steps.txt, steps.tsv, level-*.txt, assemble.txt: %zu steps (%zu done) in %d level%s; "
              "%s of training left, the longest chain %s (core-seconds of the reference machine)\n"
              "run them, e.g.: tools/drivers/parallel/run_plan.sh %s --jobs 2   or   tools/drivers/slurm/submit_plan.sh %s\n",
              dir.c_str(), plan.steps.size(), done, levels, levels == 1 ? "" : "s",
              FormatDuration(j["total_core_seconds"].get<double>()).c_str(),
              FormatDuration(j["critical_path_core_seconds"].get<double>()).c_str(), dir.c_str(), dir.c_str());
}

void CheckPlanFlags(bool plan, const std::string& step, bool train) {
  if (plan && !step.empty()) throw std::invalid_argument("--plan and --step " + step + ": one or the other");
  if (!step.empty() && !train) throw std::invalid_argument("--step " + step + " with --no-train: a step trains");
}

void CheckStepAgainstPlanFolder(const WorkPlan& plan, const std::string& step, const fs::path& dir) {
  const fs::path file = dir / "plan.json";
  if (!fs::exists(file)) return;
  const std::vector<std::string>& mine = FindStep(plan, step, plan.job).command;
  std::vector<std::string> theirs;
  bool listed = false;
  try {
    std::ifstream in(file);
    const json j = json::parse(in);
    if (j.at("format") != "blocks-plan/1") throw std::runtime_error("format " + j.at("format").dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
    for (const json& s : j.at("steps"))
      if (s.at("name") == step) {
        theirs = s.at("command").get<std::vector<std::string>>();
        listed = true;
      }
  } catch (const std::exception& e) {
    throw std::invalid_argument(file.string() + ": not a plan this program reads (" + e.what() +
                                "); write it again with --plan, or remove it");
  }
  const auto same = [&] { return theirs.size() == mine.size() && std::equal(mine.begin() + 1, mine.end(), theirs.begin() + 1); };
  if (!listed || !same())
    throw std::invalid_argument("--step " + step + ": " + file.string() + " was written for other options (" +
                                (listed ? "its command: " + ShellCommand(theirs) : "no step of that name") +
                                "; this one: " + ShellCommand(mine) +
                                "); run the plan's own command, or write the plan again with --plan");
}

const PlanStep& FindStep(const WorkPlan& plan, const std::string& name, const std::string& what) {
  const auto it = std::find_if(plan.steps.begin(), plan.steps.end(), [&](const PlanStep& p) { return p.name == name; });
  if (it != plan.steps.end()) return *it;
  std::string names;
  for (const PlanStep& p : plan.steps) names += (names.empty() ? "" : " ") + p.name;
  throw std::invalid_argument("--step " + name + ": not a step of this " + what + " (with these options its steps are: " + names + ")");
}

}  // namespace blocks::tools
