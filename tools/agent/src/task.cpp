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

TaskStepper::TaskStepper(const learn::Split& split, int task_index) : split_(&split) {
  if (task_index < 0 || task_index >= static_cast<int>(split.tasks.size()))
    throw std::invalid_argument("task " + std::to_string(task_index) + " outside the " + split.name + " split (0.." +
                                std::to_string(static_cast<int>(split.tasks.size()) - 1) + ")");
  task_ = &split.tasks[static_cast<size_t>(task_index)];
  const std::vector<sim::Vec3> first = ToSimPositions(task_->states.front());
  simulator_ = std::make_unique<sim::Simulator>(sim::WorldModel{}, first);
  simulator_->Settle();
  const sim::WorldState settled = simulator_->State();
  for (size_t i = 0; i < first.size(); ++i)
    initial_settle_ = std::max(initial_settle_, sim::Distance(first[i], settled.blocks[i].position) / learn::kBlockSide);
}

TaskStepper::~TaskStepper() = default;

const sim::WorldModel& TaskStepper::world_model() const { return simulator_->model(); }
sim::WorldState TaskStepper::State() const { return simulator_->State(); }

learn::Example TaskMoveOn(const learn::Split& split, const learn::Task& task, size_t move, const learn::World& board,
                          int instruction_set, int* index) {
  if (move >= task.moves.size())
    throw std::invalid_argument("task " + task.name + " has no move left (all " + std::to_string(task.moves.size()) + " done)");
  const learn::Task::Move& tm = task.moves[move];
  if (instruction_set < -1 || instruction_set >= tm.end - tm.begin)
    throw std::invalid_argument("instruction set " + std::to_string(instruction_set) + " outside 0.." +
                                std::to_string(tm.end - tm.begin - 1) + " (task " + task.name + ")");
  const int b = tm.moved_block;
  const learn::World& after = task.states[static_cast<size_t>(tm.finish)];
  // The move on the board as it is now: the recorded block where it lies, its recorded target.
  learn::Example ex;
  ex.world = board;
  ex.source = ex.world.xyz.col(b);
  ex.target = after.xyz.col(b);
  ex.moved_block = b;
  ex.task = task.name;
  ex.move = static_cast<int>(move);
  ex.line = task.line;
  const int i = instruction_set < 0 ? -1 : tm.begin + instruction_set;
  if (i >= 0 || tm.end > tm.begin) ex.instruction = split.examples[static_cast<size_t>(i >= 0 ? i : tm.begin)].instruction;
  if (index != nullptr) *index = i;
  return ex;
}

learn::Example TaskStepper::Next(int instruction_set, int* index) const {
  return TaskMoveOn(*split_, *task_, next_, WorldFromState(simulator_->State()), instruction_set, index);
}

TaskMoveRecord TaskStepper::Step(const MovePlan& plan, MoveContext context, Frames frames) {
  const learn::Example ex = Next(-1);
  const learn::World& after = task_->states[static_cast<size_t>(task_->moves[next_].finish)];
  context.gold = GoldMove{ex.source, ex.target, ex.moved_block};
  TaskMoveRecord r;
  sim::MoveRecording recording;
  r.record = RunMove(*simulator_, plan, context, frames == Frames::kAnimate ? &recording : nullptr);
  r.frames = std::move(recording.frames);
  r.plan = plan;
  const sim::WorldState now = simulator_->State();
  for (int k = 0; k < after.num_blocks; ++k) {
    const double d = learn::BlockDistance(FromSim(now.blocks[static_cast<size_t>(k)].position), after.xyz.col(k));
    r.drift.push_back(d);
    r.drift_mean += d / after.num_blocks;
    r.drift_max = std::max(r.drift_max, d);
  }
  ++next_;
  return r;
}

TaskRun RunTask(const learn::Split& split, int task_index, const TaskMover& mover) {
  TaskStepper stepper(split, task_index);
  const learn::Task& task = stepper.task();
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
  run.world_model = stepper.world_model();
  run.states.push_back(stepper.State());
  run.initial_settle = stepper.initial_settle();
  while (!stepper.Done()) {
    const size_t m = stepper.NextMove();
    int index = -1;
    const learn::Example ex = stepper.Next(gold ? -1 : mover.instruction_set, &index);
    MovePlan plan;
    if (gold) {
      plan = GoldPlan(ex);
    } else {
      // A move is a run of its own (agent::PlanPair's seeding rule: seed TaskMoveSeed(m, set)).
      PairRun pair_run;
      pair_run.protocol = mover.protocol;
      pair_run.follow = mover.follow;
      pair_run.seed = TaskMoveSeed(m, mover.instruction_set);
      PairPlans p = PlanPair(*mover.models, {&ex}, pair_run);
      for (const auto q : learn::kQuantities) plan.of(q) = std::move(p.of(q).front());
    }
    MoveContext c = ContextOf(ex, split.name, index);
    c.name = split.name + " " + task.name + " move " + std::to_string(m) +
             (gold ? std::string(" (gold)") : " instruction " + std::to_string(mover.instruction_set));
    c.models = run.models;
    c.protocol = run.protocol;
    run.moves.push_back(stepper.Step(plan, c, mover.frames));
    run.states.push_back(stepper.State());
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
          {"tilted_after", run.moves.empty() ? 0 : run.moves.back().record.physics.tilted.value_or(0)},
          {"on_two_supports_after", run.moves.empty() ? 0 : run.moves.back().record.physics.on_two_supports.value_or(0)},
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
  s.tilted_by_move.assign(n, 0);
  s.two_supports_by_move.assign(n, 0);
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
      s.tilted_by_move[m] += t.record.physics.tilted.value_or(0);
      s.two_supports_by_move[m] += t.record.physics.on_two_supports.value_or(0);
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
          {"tilted_by_move", s.tilted_by_move},
          {"on_two_supports_by_move", s.two_supports_by_move},
          {"final_drift_max", {{"mean", s.final_drift_max.mean}, {"median", s.final_drift_max.median}}}};
}

}  // namespace blocks::agent
