// Whole corpus tasks in one simulator: the moves of a recorded task executed one after another,
// the board carried over from move to move -- by the recorded (gold) moves, which measures the
// simulator's drift from the recorded states, or by a model's, which measures how error grows
// when the robot's own mistakes change the board the next instruction refers to.
//
// Identity on a drifted board: block k of the simulator is block k of every recorded state (the
// corpus keeps block indices across states). A move's gold source is where the recorded moved
// block is now on the simulated board; its gold target is the block's recorded position in the
// next state. The instruction is the recorded one.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "blocks/agent/episode.h"
#include "blocks/agent/models.h"
#include "blocks/agent/plan.h"
#include "blocks/agent/protocol.h"
#include "blocks/learn/data.h"
#include "blocks/learn/metric.h"
#include "blocks/sim/simulator.h"
#include "blocks/sim/types.h"

namespace blocks::agent {

// Who makes the moves of a task.
struct TaskMover {
  const ModelSet* models = nullptr;  // nullptr: the recorded (gold) moves
  Protocol protocol = Protocol::kNone;
  FollowSettings follow;
  // The k-th instruction of every move (the corpus has 9 per move; 0..8). Ignored for gold moves.
  int instruction_set = 0;
  Frames frames = Frames::kNone;  // kAnimate: keep every move's animation frames
};

struct TaskMoveRecord {
  MoveRecord record;  // the move as executed, with its gold (see above)
  MovePlan plan;      // with the grounded advice (for the image overlay)
  // Block lengths: every block's simulated position after the move vs the recorded next state.
  std::vector<double> drift;
  double drift_mean = 0, drift_max = 0;
  std::vector<sim::MoveFrame> frames;  // with TaskMover::frames == kAnimate
};

struct TaskRun {
  std::string split, task;
  int instruction_set = -1;  // -1: gold moves
  std::string models;
  Protocol protocol = Protocol::kNone;
  double initial_settle = 0;  // block lengths: the largest move while the first recorded board settled
  std::vector<TaskMoveRecord> moves;
  // The simulated board before the first move and after each move (moves.size() + 1 states).
  sim::WorldModel world_model;
  std::vector<sim::WorldState> states;
  int Fallen() const;
  double FinalDriftMax() const { return moves.empty() ? 0.0 : moves.back().drift_max; }
};

// Move `move` of `task` (a task of `split`) on `board` as it is now (see above): the recorded
// instruction of `instruction_set` (0..8; -1: the move's first), its index in the split (-1 for -1),
// the gold source where the recorded block lies on `board`, the gold target its recorded place
// after the move. Throws std::invalid_argument for a move past the task's last or an instruction
// set the move does not have.
learn::Example TaskMoveOn(const learn::Split& split, const learn::Task& task, size_t move, const learn::World& board,
                          int instruction_set, int* index = nullptr);

// A corpus task stepped move by move on one simulated board: RunTask's loop, and the Python
// environment's whole-task mode, where the moves come from outside.
class TaskStepper {
 public:
  // Settles the task's first recorded board. Throws std::invalid_argument for an index outside the split.
  TaskStepper(const learn::Split& split, int task_index);
  ~TaskStepper();
  TaskStepper(const TaskStepper&) = delete;
  TaskStepper& operator=(const TaskStepper&) = delete;

  bool Done() const { return next_ >= task_->moves.size(); }
  size_t NextMove() const { return next_; }
  const learn::Task& task() const { return *task_; }
  // The next move as the board is now (see above): the recorded instruction of `instruction_set`
  // (0..8; -1: the move's first, for captions of gold moves), its index in the split (-1 for -1).
  // Throws std::invalid_argument for an instruction set the move does not have.
  learn::Example Next(int instruction_set, int* index = nullptr) const;
  // Executes `plan` as the next move; the record carries `context` with the move's gold.
  TaskMoveRecord Step(const MovePlan& plan, MoveContext context, Frames frames = Frames::kNone);
  const sim::WorldModel& world_model() const;
  sim::WorldState State() const;
  double initial_settle() const { return initial_settle_; }

 private:
  const learn::Split* split_;
  const learn::Task* task_;
  size_t next_ = 0;
  double initial_settle_ = 0;
  std::unique_ptr<sim::Simulator> simulator_;
};

// Executes task `task_index` of `split`. Throws std::invalid_argument for an index outside the
// split, an instruction set outside 0..8 (or beyond a move's instructions), or a mover whose
// models cannot serve the protocol.
TaskRun RunTask(const learn::Split& split, int task_index, const TaskMover& mover);

nlohmann::json ToJson(const TaskRun& run);

// What many task runs add up to, per move index (0-based): the mean over runs.
struct TaskSummary {
  int runs = 0;
  int moves_per_task = 0;
  std::vector<double> drift_mean_by_move;   // block lengths, mean over runs of the per-run mean drift
  std::vector<double> drift_max_by_move;    // block lengths, mean over runs of the per-run worst block
  std::vector<double> source_error_by_move, target_error_by_move;  // block lengths, model error (gold: 0)
  std::vector<double> placement_error_by_move;                     // block lengths, rest vs gold target
  std::vector<int> fallen_by_move;                                 // blocks fallen, summed over runs
  // Blocks tilted more than 10 degrees / resting on two supports after the move, summed over runs.
  std::vector<int> tilted_by_move, two_supports_by_move;
  int runs_within_0_25 = 0;  // runs whose every block ends within 0.25 block lengths of the recorded final state
  learn::ErrorSummary final_drift_max;
};
// Throws std::invalid_argument for no runs.
TaskSummary SummarizeTasks(const std::vector<TaskRun>& runs);
nlohmann::json ToJson(const TaskSummary& s);

}  // namespace blocks::agent
