// The episode loop as an environment with Gymnasium's shape (reset, step), for the Python
// bindings and any other driver: a recorded move of a split (one step), or a whole corpus task
// (ten steps on one simulated board, carried over). The action is a plan -- a model pair's
// (PlanOne) or any model's points (PointPlan); the reward is minus the placement error.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "blocks/agent/episode.h"
#include "blocks/agent/task.h"
#include "blocks/learn/data.h"

namespace blocks::agent {

struct EnvironmentOptions {
  bool whole_task = false;
  // Whole-task mode: which of a move's recorded instructions is shown (0..8).
  int instruction_set = 0;
  Frames frames = Frames::kNone;  // kAnimate: keep the move's animation frames in the result
};

struct EnvObservation {
  learn::World board;       // where the blocks are now (m)
  std::string instruction;  // the instruction to carry out next ("" once terminated)
};

struct EnvStep {
  EnvObservation observation;
  MoveRecord record;        // the move as executed (as `blocks episode` records it)
  double reward = 0;        // minus the placement error vs gold, block lengths
  bool terminated = false;  // the episode (one move, or the task's last) is over
  // For drawing the move: the boards before and after, the plan, the animation frames.
  sim::WorldModel world_model;
  sim::WorldState before, after;
  MovePlan plan;
  std::vector<sim::MoveFrame> frames;
  std::vector<double> drift;  // whole-task mode: every block's distance from its recorded position (block lengths)
};

class Environment {
 public:
  // The split outlives the environment.
  Environment(const learn::Split& split, EnvironmentOptions options);
  ~Environment();
  Environment(const Environment&) = delete;
  Environment& operator=(const Environment&) = delete;

  // One move: `index` is an instruction of the split; whole task: a task of the split. Throws
  // std::invalid_argument for an index outside the split.
  EnvObservation Reset(int index);
  // Executes `plan` as the current move. `models` and `protocol` are recorded with the move (the
  // model directory whose plan it is; "" for other points). Throws std::logic_error when the
  // episode is over or was never reset.
  EnvStep Step(const MovePlan& plan, const std::string& models = "", Protocol protocol = Protocol::kNone);

  // The move asked for now, with its gold on the current board.
  const learn::Example& Current() const;
  int CurrentIndex() const { return current_index_; }  // in the split (-1 before Reset)
  bool Terminated() const { return terminated_; }
  const learn::Split& split() const { return *split_; }
  const EnvironmentOptions& options() const { return options_; }

 private:
  void Advance();  // whole task: the next move's example

  const learn::Split* split_;
  EnvironmentOptions options_;
  std::unique_ptr<TaskStepper> task_;
  learn::Example current_;
  int current_index_ = -1;
  bool terminated_ = true;
};

}  // namespace blocks::agent
