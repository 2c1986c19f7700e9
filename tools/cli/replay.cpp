// `blocks replay`: executes every gold move of the corpus in the physics simulator and checks
// where the block comes to rest against the recorded next state.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "blocks/agent/episode.h"
#include "blocks/agent/task.h"
#include "blocks/learn/data.h"
#include "blocks/learn/model_io.h"
#include "common/progress.h"
#include "common/util.h"
#include "cli/commands.h"

namespace blocks::tools {

namespace {

struct ReplayOptions {
  std::string data;
  std::string split = "all";
  std::string json_file;
  int jobs = 1;
  bool per_instruction = false;
  bool whole_tasks = false;
};

struct ReplayRecord {
  std::string split, task;
  int move = 0;
  double rest_error = 0;         // block lengths, rest position vs recorded target
  double max_other = 0;          // block lengths, other blocks vs recorded positions
  double initial_settle = 0;     // block lengths, largest move while settling the recorded scene
  int fallen = 0;
  bool settled = false;
  bool picked_right = false;     // grasped the block the data says moved
  double sim_seconds = 0, wall_seconds = 0;
  std::string error;             // scene rejected
};

ReplayRecord ReplayOne(const learn::Split& split, int example_index) {
  const learn::Example& ex = split.examples[static_cast<size_t>(example_index)];
  ReplayRecord r;
  r.split = split.name;
  r.task = ex.task;
  r.move = ex.move;
  try {
    const agent::GoldReplay g = agent::ReplayGoldMove(ex, split.name);
    r.initial_settle = g.initial_settle;
    r.picked_right = g.record.physics.grasped_block == ex.moved_block;
    r.rest_error = g.rest_error;
    r.max_other = g.record.physics.max_other_displacement;
    r.fallen = g.record.physics.fallen;
    r.settled = g.record.physics.settled;
    r.sim_seconds = g.record.physics.sim_seconds;
    r.wall_seconds = g.record.physics.wall_seconds;
  } catch (const std::invalid_argument& e) {
    r.error = e.what();
  }
  return r;
}

std::string Reason(const ReplayRecord& r) {
  if (!r.error.empty()) return "scene rejected: " + r.error;
  std::string why;
  char buf[160];
  if (!r.picked_right) why += "grasped another block than the recorded one; ";
  if (r.rest_error > 0.25) {
    std::snprintf(buf, sizeof buf, "came to rest %.2f block lengths from the recorded target; ", r.rest_error);
    why += buf;
  }
  if (r.max_other > 0.1) {
    std::snprintf(buf, sizeof buf, "another block moved %.2f block lengths (%d fell); ", r.max_other, r.fallen);
    why += buf;
  }
  if (!r.settled) why += "did not come to rest in time; ";
  if (r.initial_settle > 0.01) {
    std::snprintf(buf, sizeof buf, "the recorded scene itself moved %.3f block lengths while settling; ", r.initial_settle);
    why += buf;
  }
  if (!why.empty()) why.resize(why.size() - 2);
  return why;
}

std::vector<learn::Split> LoadSplits(const ReplayOptions& o) {
  const auto dir = ResolveData(o.data);
  std::vector<learn::Split> splits;
  for (const char* s : {"train", "dev", "test"})
    if (o.split == "all" || o.split == s) splits.push_back(learn::LoadSplit(dir, s));
  std::vector<const learn::Split*> loaded;
  for (const learn::Split& s : splits) loaded.push_back(&s);
  learn::CheckSplitsShareNoTask(loaded);
  return splits;
}

// Why a whole gold task did not end where the data says: the worst block at the end, when its
// drift first passed 0.25 block lengths, and what fell.
std::string TaskReason(const agent::TaskRun& r) {
  if (r.FinalDriftMax() <= 0.25) return "";
  const auto& last = r.moves.back().drift;
  const int worst = static_cast<int>(std::max_element(last.begin(), last.end()) - last.begin());
  int first = -1;
  for (size_t m = 0; m < r.moves.size() && first < 0; ++m)
    if (r.moves[m].drift[static_cast<size_t>(worst)] > 0.25) first = static_cast<int>(m);
  char buf[256];
  std::snprintf(buf, sizeof buf, "block %d ends %.2f block lengths from the recorded final state (over 0.25 from move %d on, "
                "when block %d was moved); %d block(s) fell in the task", worst, last[static_cast<size_t>(worst)], first,
                r.moves[static_cast<size_t>(first)].record.gold->block, r.Fallen());
  return buf;
}

void RunWholeTasks(const ReplayOptions& o) {
  const std::vector<learn::Split> splits = LoadSplits(o);
  std::vector<std::pair<int, int>> work;  // (split, task)
  for (int s = 0; s < static_cast<int>(splits.size()); ++s)
    for (int t = 0; t < static_cast<int>(splits[s].tasks.size()); ++t) work.emplace_back(s, t);
  std::vector<agent::TaskRun> runs(work.size());
  const auto t0 = std::chrono::steady_clock::now();
  std::atomic<int> done{0};
  std::mutex print;
  ProgressLine progress(stderr, "tasks", static_cast<int>(work.size()));
  RunParallel(work.size(), o.jobs, [&](size_t i) {
    runs[i] = agent::RunTask(splits[static_cast<size_t>(work[i].first)], work[i].second, agent::TaskMover{});
    const int d = ++done;
    std::lock_guard<std::mutex> lock(print);
    progress.Update(d);
  });
  progress.Finish();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const agent::TaskSummary sum = agent::SummarizeTasks(runs);
  nlohmann::json failures = nlohmann::json::array(), tasks = nlohmann::json::array();
  for (const auto& r : runs) {
    const std::string why = TaskReason(r);
    if (!why.empty()) failures.push_back({{"task", r.split + " " + r.task}, {"reason", why}});
    nlohmann::json drift = nlohmann::json::array();
    for (const auto& m : r.moves) drift.push_back(m.drift_max);
    tasks.push_back({{"task", r.split + " " + r.task}, {"initial_settle", r.initial_settle}, {"drift_max_by_move", drift},
                     {"fallen", r.Fallen()}});
  }
  std::printf("replayed %d whole gold tasks (%s), the board carried over from move to move, with %d job(s) in %.1f s\n",
              sum.runs, o.split.c_str(), o.jobs, wall);
  std::printf("  every block within 0.25 block lengths of the recorded final state: %d of %d tasks\n", sum.runs_within_0_25, sum.runs);
  std::printf("  mean drift after each move (block lengths):");
  for (double d : sum.drift_mean_by_move) std::printf(" %.3f", d);
  std::printf("\n  worst block after each move, mean over tasks:");
  for (double d : sum.drift_max_by_move) std::printf(" %.3f", d);
  std::printf("\n");
  for (const auto& f : failures)
    std::printf("  %s: %s\n", f["task"].get<std::string>().c_str(), f["reason"].get<std::string>().c_str());
  if (!o.json_file.empty()) {
    nlohmann::json j = agent::ToJson(sum);
    j["tasks"] = sum.runs;
    j["tasks_within_0_25"] = sum.runs_within_0_25;
    j["failures"] = failures;
    j["per_task"] = tasks;
    j["split"] = o.split;
    learn::WriteFileAtomic(o.json_file, j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  }
}

void RunReplay(const ReplayOptions& o) {
  if (o.whole_tasks) return RunWholeTasks(o);
  const std::vector<learn::Split> splits = LoadSplits(o);
  std::vector<std::pair<int, int>> work;  // (split, move)
  for (int s = 0; s < static_cast<int>(splits.size()); ++s)
    if (o.per_instruction) {
      // One episode per instruction, as `simulate` runs them (the 9 of a move share the gold move).
      for (int i = 0; i < static_cast<int>(splits[s].examples.size()); ++i) work.emplace_back(s, i);
    } else {
      for (const auto& m : splits[s].moves) work.emplace_back(s, m.first);
    }
  std::vector<ReplayRecord> records(work.size());
  const auto t0 = std::chrono::steady_clock::now();
  RunParallel(work.size(), o.jobs, [&](size_t i) { records[i] = ReplayOne(splits[work[i].first], work[i].second); });
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  int within = 0, undisturbed = 0, picked = 0, settle_ok = 0;
  double sim_wall = 0;
  nlohmann::json failures = nlohmann::json::array();
  for (const auto& r : records) {
    const bool ok_rest = r.error.empty() && r.rest_error <= 0.25;
    const bool ok_others = r.error.empty() && r.max_other <= 0.1;
    within += ok_rest;
    undisturbed += ok_others;
    picked += r.picked_right;
    settle_ok += r.error.empty() && r.initial_settle <= 0.01;
    sim_wall += r.wall_seconds;
    const std::string why = Reason(r);
    if (!why.empty())
      failures.push_back({{"split", r.split}, {"task", r.task}, {"move", r.move}, {"rest_error", r.rest_error},
                          {"max_other_displacement", r.max_other}, {"fallen", r.fallen}, {"reason", why}});
  }
  const double n = static_cast<double>(records.size());
  std::printf("replayed %zu gold %s (%s) with %d job(s) in %.2f s: %.1f episodes/s (%.1f per core-second of episode work)\n",
              records.size(), o.per_instruction ? "episodes, one per instruction" : "moves", o.split.c_str(), o.jobs,
              wall, n / wall, n / sim_wall);
  std::printf("  at rest within 0.25 block lengths of the recorded target: %d (%.2f%%)\n", within, 100 * within / n);
  std::printf("  no other block displaced more than 0.1 block lengths:    %d (%.2f%%)\n", undisturbed, 100 * undisturbed / n);
  std::printf("  grasped the recorded block: %d; recorded scene settled within 0.01 block lengths: %d\n", picked, settle_ok);
  for (const auto& f : failures)
    std::printf("  %s %s move %d: %s\n", f["split"].get<std::string>().c_str(), f["task"].get<std::string>().c_str(),
                f["move"].get<int>(), f["reason"].get<std::string>().c_str());
  if (!o.json_file.empty()) {
    const nlohmann::json j = {{"moves", records.size()},       {"within_0_25", within},
                              {"undisturbed", undisturbed},    {"picked_recorded_block", picked},
                              {"initial_settle_ok", settle_ok}, {"episodes_per_s", n / wall},
                              {"episodes_per_core_s", n / sim_wall}, {"jobs", o.jobs},
                              {"failures", failures}};
    learn::WriteFileAtomic(o.json_file, j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  }
}

}  // namespace

void RegisterReplay(CLI::App* app) {
  auto* replay = app->add_subcommand("replay", "Execute every gold move in physics and compare with the data");
  auto o = std::make_shared<ReplayOptions>();
  replay->add_option("--data", o->data, "Data directory");
  replay->add_option("--split", o->split, "train, dev, test or all")->check(CLI::IsMember({"train", "dev", "test", "all"}));
  replay->add_option("--json", o->json_file, "Write the summary and failures as JSON");
  replay->add_option("--jobs", o->jobs, "Parallel episodes")->check(CLI::Range(1, 64));
  replay->add_flag("--per-instruction", o->per_instruction, "One episode per instruction instead of per move (benchmark)");
  replay->add_flag("--whole-tasks", o->whole_tasks,
                   "Each task's ten moves one after another in one simulator (the board carried over); drift per move")
      ->excludes("--per-instruction");
  replay->callback([o] { RunReplay(*o); });
}

}  // namespace blocks::tools
