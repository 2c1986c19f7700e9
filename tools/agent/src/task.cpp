#include "blocks/agent/task.h"

#include <algorithm>
#include <stdexcept>

#include "blocks/agent/convert.h"
#include "blocks/agent/evaluate.h"
#include "blocks/sim/simulator.h"

namespace blocks::agent {

using learn::Quantity;

int TaskRun::Fallen() const {
  int n = 0;
  for (const auto& m : moves) n += m.record.physics.fallen;
  return n;
}

TaskRun RunTask(const learn::Split& split, int task_index, const TaskMover& mover) {
  if (task_index < 0 || task_index >= static_cast<int>(split.tasks.size()))
    throw std::invalid_argument("task " + std::to_string(task_index) + " outside the " + split.name + " split (0.." +
                                std::to_string(static_cast<int>(split.tasks.size()) - 1) + ")");
  const learn::Task& task = split.tasks[static_cast<size_t>(task_index)];
  const bool gold = mover.models == nullptr;
  if (!gold && !ProtocolFits(mover.protocol, mover.models->advice()))
    throw std::invalid_argument(mover.models->dir().string() + ": protocol " + ProtocolName(mover.protocol) +
                                " needs models trained for it (these: " + learn::AdviceProtocolName(mover.models->advice()) + ")");
  TaskRun run;
  run.split = split.name;
  run.task = task.name;
  run.instruction_set = gold ? -1 : mover.instruction_set;
  run.models = gold ? "" : mover.models->dir().string();
  run.protocol = gold ? Protocol::kNone : mover.protocol;
  if (!gold)
    for (const auto& m : task.moves)
      if (mover.instruction_set < 0 || mover.instruction_set >= m.end - m.begin)
        throw std::invalid_argument("instruction set " + std::to_string(mover.instruction_set) + " outside 0.." +
                                    std::to_string(m.end - m.begin - 1) + " (task " + task.name + ")");
  const std::vector<sim::Vec3> first = ToSimPositions(task.states.front());
  sim::Simulator s(run.world_model, first);
  s.Settle();
  run.states.push_back(s.State());
  for (size_t i = 0; i < first.size(); ++i)
    run.initial_settle =
        std::max(run.initial_settle, sim::Distance(first[i], run.states.back().blocks[i].position) / learn::kBlockSide);
  for (size_t m = 0; m < task.moves.size(); ++m) {
    const learn::Task::Move& tm = task.moves[m];
    const int b = tm.moved_block;
    const learn::World& next = task.states[static_cast<size_t>(tm.finish)];
    // The move on the board as it is now: the recorded block where it lies, its recorded target.
    learn::Example ex;
    ex.world = WorldFromState(s.State());
    ex.source = ex.world.xyz.col(b);
    ex.target = next.xyz.col(b);
    ex.moved_block = b;
    ex.task = task.name;
    ex.move = static_cast<int>(m);
    ex.line = task.line;
    int index = -1;
    MovePlan plan;
    if (tm.end > tm.begin) ex.instruction = split.examples[static_cast<size_t>(tm.begin)].instruction;  // for captions
    if (gold) {
      plan = GoldPlan(ex);
    } else {
      index = tm.begin + mover.instruction_set;
      ex.instruction = split.examples[static_cast<size_t>(index)].instruction;
      for (const auto q : learn::kQuantities) {
        // The person's sentences: a seed per coordinate, move and instruction set.
        const uint64_t seed = (q == Quantity::kSource ? 1u : 2u) + 2u * (static_cast<uint64_t>(m) * 16u + static_cast<uint64_t>(mover.instruction_set));
        const auto source = MakeAdviceSource(mover.protocol, AdviceMode::kWhenWrong, seed, mover.models->Coordinate(q));
        plan.of(q) = PlanWithSource(mover.models->Coordinate(q), {&ex}, source.get(), mover.follow).front();
      }
    }
    MoveContext c = ContextOf(ex, split.name, index);
    c.name = split.name + " " + task.name + " move " + std::to_string(m) +
             (gold ? std::string(" (gold)") : " instruction " + std::to_string(mover.instruction_set));
    c.models = run.models;
    c.protocol = run.protocol;
    TaskMoveRecord r;
    sim::MoveRecording recording;
    r.record = RunMove(s, plan, c, mover.frames == Frames::kAnimate ? &recording : nullptr);
    r.frames = std::move(recording.frames);
    r.plan = std::move(plan);
    run.states.push_back(s.State());
    const sim::WorldState& now = run.states.back();
    for (int k = 0; k < next.num_blocks; ++k) {
      const double d = learn::BlockDistance(FromSim(now.blocks[static_cast<size_t>(k)].position), next.xyz.col(k));
      r.drift.push_back(d);
      r.drift_mean += d / next.num_blocks;
      r.drift_max = std::max(r.drift_max, d);
    }
    run.moves.push_back(std::move(r));
  }
  return run;
}

nlohmann::json ToJson(const TaskRun& run) {
  nlohmann::json moves = nlohmann::json::array();
  for (const auto& m : run.moves)
    moves.push_back({{"record", ToJson(m.record)}, {"drift", m.drift}, {"drift_mean", m.drift_mean}, {"drift_max", m.drift_max}});
  return {{"split", run.split},
          {"task", run.task},
          {"instruction_set", run.instruction_set},
          {"mover", run.instruction_set < 0 ? "gold" : "models"},
          {"models", run.models},
          {"protocol", ProtocolName(run.protocol)},
          {"initial_settle", run.initial_settle},
          {"fallen", run.Fallen()},
          {"final_drift_max", run.FinalDriftMax()},
          {"moves", moves}};
}

TaskSummary SummarizeTasks(const std::vector<TaskRun>& runs) {
  if (runs.empty()) throw std::invalid_argument("no task runs to summarise");
  TaskSummary s;
  s.runs = static_cast<int>(runs.size());
  size_t n = 0;
  for (const auto& r : runs) n = std::max(n, r.moves.size());
  s.moves_per_task = static_cast<int>(n);
  std::vector<int> count(n, 0);
  s.drift_mean_by_move.assign(n, 0);
  s.drift_max_by_move.assign(n, 0);
  s.source_error_by_move.assign(n, 0);
  s.target_error_by_move.assign(n, 0);
  s.placement_error_by_move.assign(n, 0);
  s.fallen_by_move.assign(n, 0);
  std::vector<double> finals;
  for (const auto& r : runs) {
    for (size_t m = 0; m < r.moves.size(); ++m) {
      const TaskMoveRecord& t = r.moves[m];
      ++count[m];
      s.drift_mean_by_move[m] += t.drift_mean;
      s.drift_max_by_move[m] += t.drift_max;
      s.source_error_by_move[m] += t.record.ModelError(Quantity::kSource);
      s.target_error_by_move[m] += t.record.ModelError(Quantity::kTarget);
      s.placement_error_by_move[m] += t.record.PlacementErrorVsGold();
      s.fallen_by_move[m] += t.record.physics.fallen;
    }
    finals.push_back(r.FinalDriftMax());
    s.runs_within_0_25 += r.FinalDriftMax() <= 0.25;
  }
  for (size_t m = 0; m < n; ++m)
    for (auto* v : {&s.drift_mean_by_move, &s.drift_max_by_move, &s.source_error_by_move, &s.target_error_by_move,
                    &s.placement_error_by_move})
      (*v)[m] /= std::max(count[m], 1);
  s.final_drift_max = learn::Summarize(finals);
  return s;
}

nlohmann::json ToJson(const TaskSummary& s) {
  return {{"runs", s.runs},
          {"moves_per_task", s.moves_per_task},
          {"runs_within_0_25", s.runs_within_0_25},
          {"drift_by_move", s.drift_mean_by_move},
          {"drift_max_by_move", s.drift_max_by_move},
          {"source_error_by_move", s.source_error_by_move},
          {"target_error_by_move", s.target_error_by_move},
          {"placement_error_by_move", s.placement_error_by_move},
          {"fallen_by_move", s.fallen_by_move},
          {"final_drift_max", {{"mean", s.final_drift_max.mean}, {"median", s.final_drift_max.median}}}};
}

}  // namespace blocks::agent
