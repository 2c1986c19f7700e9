// Cores shared with other training that runs at the same time (the table's and the
// cross-validation's steps on one machine, tools/experiments/step_scheduler.h). Each model of a pair trains
// while it holds a turn, so several pairs overlap without oversubscribing the cores, and a core
// that one model frees (a source that trains faster than its target) goes to the next waiting
// model. The results never depend on it: each model trains on one thread.
#pragma once

#include "blocks/learn/data.h"

namespace blocks::learn {

class CoreShare {
 public:
  virtual ~CoreShare() = default;
  // Before the first Take: how many models this work will ask turns for, so that the scheduler
  // counts the cores they will need before it starts other work. (A Take without it counts as one.)
  virtual void Expect(int /*models*/) {}
  // Blocks until the model that predicts `q` may run; throws (std::runtime_error) when the work it
  // belongs to is cancelled.
  virtual void Take(Quantity q) = 0;
  virtual void Give(Quantity q) = 0;
};

// A model's turn for its whole training: none without a share.
class CoreTurn {
 public:
  CoreTurn(CoreShare* share, Quantity q) : share_(share), q_(q) {
    if (share_ != nullptr) share_->Take(q_);
  }
  ~CoreTurn() {
    if (share_ != nullptr) share_->Give(q_);
  }
  CoreTurn(const CoreTurn&) = delete;
  CoreTurn& operator=(const CoreTurn&) = delete;

 private:
  CoreShare* share_;
  Quantity q_;
};

}  // namespace blocks::learn
