#include "blocks/agent/environment.h"

#include <stdexcept>

#include "blocks/agent/convert.h"

namespace blocks::agent {

Environment::Environment(const learn::Split& split, EnvironmentOptions options) : split_(&split), options_(options) {
  if (options_.instruction_set < 0 || options_.instruction_set > 8)
    throw std::invalid_argument("instruction set " + std::to_string(options_.instruction_set) + " outside 0..8");
}

Environment::~Environment() = default;

EnvObservation Environment::Reset(int index) {
  task_.reset();
  if (options_.whole_task) {
    task_ = std::make_unique<TaskStepper>(*split_, index);
    Advance();
  } else {
    if (index < 0 || index >= static_cast<int>(split_->examples.size()))
      throw std::invalid_argument("index " + std::to_string(index) + " outside the " + split_->name + " split (0.." +
                                  std::to_string(split_->examples.size() - 1) + ")");
    current_ = split_->examples[static_cast<size_t>(index)];
    current_index_ = index;
  }
  terminated_ = false;
  return {current_.world, current_.instruction};
}

void Environment::Advance() { current_ = task_->Next(options_.instruction_set, &current_index_); }

const learn::Example& Environment::Current() const {
  if (current_index_ < 0) throw std::logic_error("the environment was never reset");
  return current_;
}

EnvStep Environment::Step(const MovePlan& plan, const std::string& models, Protocol protocol) {
  if (current_index_ < 0) throw std::logic_error("step before reset: call reset() first");
  if (terminated_) throw std::logic_error("the episode is over: call reset() to start another");
  MoveContext c = ContextOf(current_, split_->name, current_index_);
  c.models = models;
  c.protocol = protocol;
  EnvStep out;
  out.plan = plan;
  if (!task_) {
    // As `blocks episode` runs a recorded move: a fresh simulator on the recorded board.
    EpisodeResult e = RunEpisode(current_.world, plan, c, options_.frames);
    out.record = std::move(e.record);
    out.world_model = e.world_model;
    out.before = std::move(e.before);
    out.after = std::move(e.after);
    out.frames = std::move(e.frames);
    out.terminated = true;
    out.observation = {WorldFromState(out.after), ""};
  } else {
    c.name = split_->name + " " + task_->task().name + " move " + std::to_string(task_->NextMove()) + " instruction " +
             std::to_string(options_.instruction_set);
    out.world_model = task_->world_model();
    out.before = task_->State();
    TaskMoveRecord r = task_->Step(plan, c, options_.frames);
    out.record = std::move(r.record);
    out.frames = std::move(r.frames);
    out.drift = std::move(r.drift);
    out.after = task_->State();
    out.terminated = task_->Done();
    if (!out.terminated) Advance();
    out.observation = {WorldFromState(out.after), out.terminated ? "" : current_.instruction};
  }
  out.reward = -out.record.PlacementErrorVsGold();
  terminated_ = out.terminated;
  return out;
}

}  // namespace blocks::agent
