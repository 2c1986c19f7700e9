// Whole-run progress of a job made of steps of known relative cost (`blocks table`'s models): how
// many steps are done, and an ETA for the rest at the rate observed so far.
//
// Each step's cost is an estimate in core-seconds of the reference machine (RESULTS names it);
// only the costs' ratios matter, since the ETA divides the cost left by the cost done per second
// of this run. Steps may run concurrently (the table's squares grounding model trains beside the
// pairs), so a step reports the share of it done from any thread.
#pragma once

#include <cstddef>
#include <mutex>
#include <string>
#include <vector>

namespace blocks::tools {

class RunProgress {
 public:
  // Adds a step to the plan and returns its index. A cached step costs nothing and counts as done.
  size_t Plan(std::string name, double cost_core_seconds, bool cached);

  // Share of step `i` done, in [0, 1], of which `before_run` was done before this run (a resumed
  // step: that share is not this run's work, so it does not count towards the rate). A share
  // outside [0, 1], or an index not planned, throws std::invalid_argument naming the step or
  // index. Thread-safe; a share never goes back.
  void Report(size_t i, double fraction, double before_run = 0);
  void Finish(size_t i) { Report(i, 1.0); }

  size_t steps() const;           // planned, cached ones included
  size_t finished_steps() const;  // done, cached ones included
  // Seconds left at this run's rate: cost left / (cost done since the start / elapsed). Negative
  // (unknown) until some cost is done or when `elapsed_seconds` is not positive.
  double EtaSeconds(double elapsed_seconds) const;

 private:
  struct Step {
    std::string name;
    double cost = 0;      // core-seconds on the reference machine
    bool cached = false;  // done before this run: excluded from the rate
    double done = 0;      // share done
    double before = 0;    // share done before this run (resumed)
  };
  mutable std::mutex mu_;
  std::vector<Step> steps_;
};

}  // namespace blocks::tools
