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

// Whose work a planned step is: this run's, or another process's (`table --step NAME` runs one
// step of the plan; the others count among the plan's steps, and as done if they are, but not in
// this run's share done or its ETA, which would otherwise cover work this process never does).
enum class StepOwner { kThisRun, kElsewhere };

class RunProgress {
 public:
  // Adds a step to the plan and returns its index. A cached step costs nothing and counts as done.
  size_t Plan(std::string name, double cost_core_seconds, bool cached, StepOwner owner = StepOwner::kThisRun);

  // Share of step `i` done, in [0, 1], of which `before_run` was done before this run (a resumed
  // step: that share is not this run's work, so it does not count towards the rate). A share
  // outside [0, 1], or an index not planned, throws std::invalid_argument naming the step or
  // index. Thread-safe; a share never goes back.
  void Report(size_t i, double fraction, double before_run = 0);
  // Step `i` is done, of which `before_run` before this run. Unlike a report, this may raise the
  // earlier share after this run's work is recorded: a step whose parts report only the work they
  // do (a pair's side finished before a resume reports nothing) knows it only at its end.
  void Finish(size_t i, double before_run = 0);

  // The share of the whole run's cost done, cached steps included, in [0, 1] (1 for a run without
  // cost: all its steps are then weighed alike). Steps planned as kElsewhere are left out.
  double DoneShare() const;
  std::string name(size_t i) const;  // step `i`'s (throws std::invalid_argument if not planned)
  size_t steps() const;           // planned, cached ones included
  size_t finished_steps() const;  // done, cached ones included (and kElsewhere ones cached)
  // Seconds left at this run's rate: cost left / (cost done since the start / elapsed), of the
  // steps this run does (kThisRun). Negative (unknown) until some cost is done or when
  // `elapsed_seconds` is not positive.
  double EtaSeconds(double elapsed_seconds) const;

 private:
  struct Step {
    std::string name;
    double cost = 0;      // core-seconds on the reference machine
    bool cached = false;  // done before this run: excluded from the rate
    double done = 0;      // share done
    double before = 0;    // share done before this run (resumed)
    bool elsewhere = false;  // StepOwner::kElsewhere
  };
  void CheckPlanned(size_t i) const;  // (mu_ held) throws std::invalid_argument naming the index
  mutable std::mutex mu_;
  std::vector<Step> steps_;
};

// The share done of a step made of two sides (a model pair, a region-classifier pair) that train
// `epochs` epochs each and report each epoch they run: side k's report of epoch e tells that e of
// its epochs are done and, at its first report in this run, that e - 1 were done before it.
class PairProgress {
 public:
  PairProgress(RunProgress* progress, size_t index) : progress_(progress), index_(index) {}
  // Thread-safe (the sides may train at once). `side` is 0 or 1; throws std::invalid_argument on
  // another side, an epoch outside [1, epochs] or epochs that change.
  void Report(int side, int epoch_done, int epochs);
  // The pair's training returned: a side that reported nothing had all its epochs done before
  // this run.
  void Finish();

 private:
  double BeforeShare() const;  // (mu_ held)
  RunProgress* progress_;
  size_t index_;
  std::mutex mu_;
  int epochs_ = 0;
  int epoch_[2] = {0, 0};
  int before_[2] = {-1, -1};  // -1: no report from the side yet
};

}  // namespace blocks::tools
