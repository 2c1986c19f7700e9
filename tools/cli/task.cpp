// `blocks task`: one corpus task's moves one after another in one simulator, and the batch of
// every task behind `simulate --whole-tasks`. The agent layer runs them (agent::RunTask).
#include <chrono>
#include <cstdio>
#include <mutex>

#include "blocks/agent/evaluate.h"
#include "blocks/agent/task.h"
#include "blocks/learn/model_io.h"
#include "common/files.h"
#include "common/progress.h"
#include "common/util.h"
#include "experiments/episode_batch.h"
#include "experiments/test_ledger.h"
#include "cli/commands.h"
#include "media/episode_images.h"
#include "experiments/task_batch.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct TaskOpts {
  WholeTaskOptions batch;
  int index = -1;
  int instruction_set = 0;
  int size = 512;
  bool gold = false;
  bool no_images = false;
  bool animate = false;
};

void PrintPerMove(const agent::TaskSummary& s, bool gold) {
  std::printf("  move:          ");
  for (int m = 0; m < s.moves_per_task; ++m) std::printf(" %5d", m + 1);
  std::printf("\n  drift (mean):  ");
  for (double d : s.drift_mean_by_move) std::printf(" %5.2f", d);
  std::printf("\n  drift (worst): ");
  for (double d : s.drift_max_by_move) std::printf(" %5.2f", d);
  if (!gold) {
    std::printf("\n  source error:  ");
    for (double d : s.source_error_by_move) std::printf(" %5.2f", d);
    std::printf("\n  target error:  ");
    for (double d : s.target_error_by_move) std::printf(" %5.2f", d);
  }
  std::printf("\n  placement:     ");
  for (double d : s.placement_error_by_move) std::printf(" %5.2f", d);
  std::printf("\n  fallen:        ");
  for (int d : s.fallen_by_move) std::printf(" %5d", d);
  std::printf("\n  tilted:        ");
  for (int d : s.tilted_by_move) std::printf(" %5d", d);
  std::printf("\n  two supports:  ");
  for (int d : s.two_supports_by_move) std::printf(" %5d", d);
  std::printf("\n  (block lengths; drift: every block vs the recorded state after the move)\n");
}

void RunTaskCommand(const TaskOpts& o) {
  if (o.gold == !o.batch.models.empty()) throw std::invalid_argument("give either --gold or --models DIR");
  const learn::Split split = learn::LoadSplit(ResolveData(o.batch.data), o.batch.split);
  std::optional<agent::ModelSet> models;
  agent::TaskMover mover;
  if (!o.gold) {
    agent::LoadOptions lo;
    lo.threads = InteractiveThreads();
    lo.allow_unfinished = o.batch.allow_unfinished;
    models.emplace(agent::ModelSet::Load(o.batch.models, lo));
    WarnIfUnfinished(*models);
    mover.models = &*models;
    mover.protocol = agent::ParseProtocol(o.batch.protocol);
    mover.follow = agent::FollowFor(mover.protocol, *models, o.batch.no_follow);
    mover.instruction_set = o.instruction_set;
  }
  if (o.animate) mover.frames = agent::Frames::kAnimate;
  const agent::TaskRun run = agent::RunTask(split, o.index, mover);
  json j = agent::ToJson(run);
  WriteFolderAtomically(o.batch.out, "task.json", [&](const fs::path& tmp) {
    if (!o.no_images) {
      render::Renderer renderer;
      render::RenderOptions ro;
      ro.width = ro.height = o.size;
      json images = json::array();
      for (size_t k = 0; k < run.states.size(); ++k) {
        // State k with the marks of the move about to be made (the last: of the move that made it).
        const size_t m = std::min(k, run.moves.size() - 1);
        const agent::TaskMoveRecord& mv = run.moves[m];
        char label[64];
        std::snprintf(label, sizeof label, k < run.moves.size() ? "state %zu, move %zu" : "state %zu (end)", k, m + 1);
        const render::Image im = RenderState(renderer, run.world_model, run.states[k], agent::MarksOf(mv.record), &mv.plan,
                                             EpisodeCaption(mv.record, label), ro);
        char name[32];
        std::snprintf(name, sizeof name, "state_%02zu.png", k);
        render::WritePng(tmp / name, im, {{"Task", run.split + " " + run.task}});
        images.push_back((fs::path(o.batch.out) / name).string());
      }
      json animations = json::array();
      for (size_t m = 0; o.animate && m < run.moves.size(); ++m) {
        char name[32];
        std::snprintf(name, sizeof name, "move_%02zu.gif", m + 1);
        const agent::TaskMoveRecord& mv = run.moves[m];
        render::WriteGif(tmp / name, AnimateMove(renderer, run.world_model, mv.frames, mv.record, &mv.plan,
                                                 "move " + std::to_string(m + 1), o.size));
        animations.push_back((fs::path(o.batch.out) / name).string());
      }
      j["images"] = images;
      if (o.animate) j["animations"] = animations;
    }
    learn::WriteFileAtomic(tmp / "task.json", j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  });
  const agent::TaskSummary s = agent::SummarizeTasks({run});
  std::printf("%s %s, %s: %zu moves, %d block(s) fell, every block within %.2f block lengths of the recorded final state\n",
              run.split.c_str(), run.task.c_str(), o.gold ? "gold moves" : ("instruction set " + std::to_string(o.instruction_set)).c_str(),
              run.moves.size(), run.Fallen(), run.FinalDriftMax());
  PrintPerMove(s, o.gold);
  std::printf("wrote %s/task.json%s%s\n", o.batch.out.c_str(), o.no_images ? "" : " and state_00..NN.png",
              o.animate ? " and move_01..NN.gif" : "");
}

}  // namespace

void SimulateWholeTasks(const WholeTaskOptions& o) {
  const learn::Split split = learn::LoadSplit(ResolveData(o.data), o.split);
  agent::LoadOptions lo;
  lo.allow_unfinished = o.allow_unfinished;
  const agent::ModelSet models = agent::ModelSet::Load(o.models, lo);
  WarnIfUnfinished(models);
  agent::TaskMover mover;
  mover.models = &models;
  mover.protocol = agent::ParseProtocol(o.protocol);
  mover.follow = agent::FollowFor(mover.protocol, models, o.no_follow);
  if (!agent::ProtocolFits(mover.protocol, models.advice()))
    throw std::invalid_argument(o.models + ": --protocol " + o.protocol + " needs models trained for it");
  int sets = 0;
  for (const auto& t : split.tasks)
    for (const auto& m : t.moves) sets = sets == 0 ? m.end - m.begin : std::min(sets, m.end - m.begin);
  MakeOutputDirectory(o.out);
  const DirectoryLock folder_lock(o.out);
  // One folder, one run: a per-episode simulate's folder (or another whole-task run's) is refused,
  // not overwritten; the same run again rewrites its own files.
  const json identity = {{"command", "simulate --whole-tasks"},
                         {"models", fs::absolute(o.models).lexically_normal().string()},
                         {"split", o.split},
                         {"protocol", o.protocol},
                         {"follow", mover.follow.enabled},
                         {"model_fingerprints", models.Fingerprint()},
                         {"data_crc32", split.checksum},
                         {"tasks", split.tasks.size()}};
  ClaimRunFolder(o.out, identity, "simulate --whole-tasks", {"summary.json", "tasks.json"});
  std::vector<std::pair<int, int>> work;  // (task, instruction set)
  for (int t = 0; t < static_cast<int>(split.tasks.size()); ++t)
    for (int k = 0; k < sets; ++k) work.emplace_back(t, k);
  std::printf("simulate --whole-tasks %s, %s, protocol %s: %zu tasks x %d instruction sets = %zu runs of %zu moves, %d job(s)\n",
              o.models.c_str(), o.split.c_str(), o.protocol.c_str(), split.tasks.size(), sets, work.size(),
              split.tasks.empty() ? size_t{0} : split.tasks[0].moves.size(), o.jobs);
  std::vector<agent::TaskRun> runs(work.size());
  std::mutex mu;
  int done = 0;
  ProgressLine progress(stderr, "runs", static_cast<int>(work.size()));
  RunParallel(work.size(), o.jobs, [&](size_t i) {
    agent::TaskMover m = mover;
    m.instruction_set = work[i].second;
    runs[i] = agent::RunTask(split, work[i].first, m);
    std::lock_guard<std::mutex> lock(mu);
    progress.Update(++done);
  });
  progress.Finish();
  const agent::TaskSummary s = agent::SummarizeTasks(runs);
  json per_run = json::array();
  for (const auto& r : runs) {
    json moves = json::array();
    for (const auto& m : r.moves)
      moves.push_back({{"source_error", m.record.ModelError(learn::Quantity::kSource)},
                       {"target_error", m.record.ModelError(learn::Quantity::kTarget)},
                       {"placement_error", m.record.PlacementErrorVsGold()},
                       {"grasped_recorded_block", m.record.physics.grasped_block == m.record.gold->block},
                       {"drift_mean", m.drift_mean}, {"drift_max", m.drift_max}, {"fallen", m.record.physics.fallen},
                     {"tilted", m.record.physics.tilted.value_or(0)}, {"on_two_supports", m.record.physics.on_two_supports.value_or(0)}});
    per_run.push_back({{"task", r.task}, {"instruction_set", r.instruction_set}, {"fallen", r.Fallen()}, {"moves", moves}});
  }
  json summary = agent::ToJson(s);
  summary["models"] = fs::absolute(o.models).lexically_normal().string();
  summary["split"] = o.split;
  summary["protocol"] = o.protocol;
  summary["follow"] = mover.follow.enabled;
  summary["blocks_fallen"] = 0;
  for (int f : s.fallen_by_move) summary["blocks_fallen"] = summary["blocks_fallen"].get<int>() + f;
  // Moves after which some block is tilted or rests on two supports ("0 fallen" does not say so).
  int moves_tilted = 0, moves_two = 0;
  for (const auto& r : runs)
    for (const auto& m : r.moves) {
      moves_tilted += m.record.physics.tilted.value_or(0) > 0;
      moves_two += m.record.physics.on_two_supports.value_or(0) > 0;
    }
  summary["moves_ending_with_a_tilted_block"] = moves_tilted;
  summary["moves_ending_with_a_block_on_two_supports"] = moves_two;
  // A test read goes on the ledger before any of its figures is written or shown.
  if (o.split == "test")
    AppendTestLedger({{o.models, models.Fingerprint()}},
                     json::array({{{"name", models.name() + " simulate --whole-tasks --protocol " + o.protocol},
                                   {"runs", s.runs},
                                   {"runs_within_0_25", s.runs_within_0_25},
                                   {"blocks_fallen", summary["blocks_fallen"]}}}));
  learn::WriteFileAtomic(fs::path(o.out) / "tasks.json", json{{"summary", summary}, {"runs", per_run}}.dump(1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  learn::WriteFileAtomic(fs::path(o.out) / "summary.json", summary.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  std::printf("%d runs: every block within 0.25 block lengths of the recorded final state in %d; %d block(s) fell\n", s.runs,
              s.runs_within_0_25, summary["blocks_fallen"].get<int>());
  std::printf("moves after which a block is tilted more than 10 degrees: %d; after which a block rests on two supports: %d\n",
              moves_tilted, moves_two);
  PrintPerMove(s, false);
  std::printf("wrote %s/summary.json and tasks.json\n", o.out.c_str());
}

void RegisterTask(CLI::App* app) {
  auto* cmd = app->add_subcommand("task", "One corpus task's moves one after another in one simulator, the board carried over");
  auto o = std::make_shared<TaskOpts>();
  cmd->add_option("--split", o->batch.split, "train, dev or test")->check(CLI::IsMember({"train", "dev", "test"}));
  cmd->add_option("--index", o->index, "Task index in the split (0-based, file order)")->required()->check(NonNegativeNumber());
  cmd->add_flag("--gold", o->gold, "The recorded moves");
  cmd->add_option("--models", o->batch.models, "Model directory: the models' moves");
  cmd->add_option("--protocol", o->batch.protocol, "Advice protocol for --models (as simulate)")
      ->check(CLI::IsMember(agent::ProtocolNames()));
  cmd->add_option("--instruction-set", o->instruction_set, "Which of a move's 9 instructions the models read (0-8)")
      ->check(CLI::Range(0, 8));
  cmd->add_flag("--no-follow", o->batch.no_follow, "The network's advised predictions as they are");
  cmd->add_option("--out", o->batch.out, "Output folder (task.json, state_NN.png)")->required();
  cmd->add_option("--data", o->batch.data, "Data directory");
  AddAllowUnfinished(cmd, &o->batch.allow_unfinished);
  cmd->add_option("--size", o->size, "Image size (px)")->check(CLI::Range(64, 4096));
  auto* no_images = cmd->add_flag("--no-images", o->no_images, "Only task.json");
  cmd->add_flag("--animate", o->animate, "Also move_NN.gif: each move in physics (perspective view)")->excludes(no_images);
  cmd->callback([o] { RunTaskCommand(*o); });
}

}  // namespace blocks::tools
