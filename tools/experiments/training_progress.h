// Training's progress for people and for log files (`train`, `table`, `demo`): the whole run's
// share done and ETA (a RunProgress over its steps, weighted by their cost) with the latest state
// of each job running, through one ProgressLine. On a terminal that is one line redrawn in place,
// so the source and target models of a pair, trained at once on two threads, share it instead of
// overwriting each other; in a log, one whole line every 5% of the run or 30 s. learn/ reports
// through its callbacks (learn::ProgressFn, RegionProgressFn, TrainGrounding's); the sinks here
// turn them into reports. Thread-safe.
#pragma once

#include <atomic>
#include <cstdio>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "blocks/learn/region_classifier.h"
#include "blocks/learn/train.h"
#include "common/progress.h"
#include "experiments/run_progress.h"

namespace blocks::tools {

class TrainingProgress {
 public:
  explicit TrainingProgress(std::FILE* out = stdout);

  // The run's steps, planned before any runs (their costs only matter relative to each other).
  size_t Plan(std::string name, double cost_core_seconds, bool cached, StepOwner owner = StepOwner::kThisRun);
  RunProgress& run() { return run_; }

  // A pair's epochs (TrainBaseline's callback) as step `index`: `label` names it on the line.
  // Each side's report says its epoch, the epoch's dev mean and whether it is the best so far.
  learn::ProgressFn PairSink(size_t index, const std::string& label);
  learn::RegionProgressFn RegionSink(size_t index, const std::string& label);
  // A grounding model's steps as step `index` (`done` and `before_run` shares of its steps).
  void GroundingStep(size_t index, const std::string& label, double done, double before_run, const std::string& status);
  // Once `*stop` is raised (another step failed), every pair's and classifier pair's next report
  // throws, so their training ends at an epoch's end (its checkpoint resumes it).
  void StopWhen(const std::atomic<bool>* stop) { stop_ = stop; }
  // Step `index` is done: its jobs leave the line.
  void Finish(size_t index);

  // Step `index` (`what`) starts: "[k/N] what: cached" (and it is finished), or "[k/N] what:
  // training (D/N steps done, training ETA T)" with T from the run's rate over `elapsed_seconds`.
  void StepStarts(size_t index, const std::string& what, bool cached, double elapsed_seconds);
  // A whole line of its own between reports (a step starting, a file written).
  void Say(const std::string& line);
  // Ends the redrawn line before other output (a table of results).
  void End();

 private:
  void Status(const std::string& job, const std::string& text);  // (mu_ held) sets or clears a job's text, then reports
  void Report();                                                    // (mu_ held)
  void ThrowIfStopped() const;
  std::mutex mu_;
  const std::atomic<bool>* stop_ = nullptr;
  RunProgress run_;
  ProgressLine line_;
  std::chrono::steady_clock::time_point start_;
  std::map<std::string, std::string> status_;  // job -> its latest state
  std::map<size_t, std::unique_ptr<PairProgress>> pairs_;
  std::map<size_t, std::string> labels_;       // step -> its jobs' label prefix
};

}  // namespace blocks::tools
