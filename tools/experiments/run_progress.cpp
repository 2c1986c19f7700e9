#include "experiments/run_progress.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace blocks::tools {

void RunProgress::CheckPlanned(size_t i) const {
  if (i >= steps_.size())
    throw std::invalid_argument("progress: step " + std::to_string(i) + " of " + std::to_string(steps_.size()));
}

size_t RunProgress::Plan(std::string name, double cost_core_seconds, bool cached, StepOwner owner) {
  if (!std::isfinite(cost_core_seconds) || cost_core_seconds < 0)
    throw std::invalid_argument("progress: step " + name + " has cost " + std::to_string(cost_core_seconds));
  std::lock_guard<std::mutex> lock(mu_);
  steps_.push_back({std::move(name), cost_core_seconds, cached, cached ? 1.0 : 0.0, 0.0, owner == StepOwner::kElsewhere});
  return steps_.size() - 1;
}

void RunProgress::Report(size_t i, double fraction, double before_run) {
  std::lock_guard<std::mutex> lock(mu_);
  CheckPlanned(i);
  Step& s = steps_[i];
  if (!(fraction >= 0 && fraction <= 1) || !(before_run >= 0 && before_run <= fraction))
    throw std::invalid_argument("progress: step " + s.name + " reported " + std::to_string(fraction) + " done, " +
                                std::to_string(before_run) + " of it before this run");
  // The share done before this run is known only while none of this run's is recorded.
  if (s.done <= s.before) s.before = std::max(s.before, before_run);
  s.done = std::max(s.done, fraction);
}

void RunProgress::Finish(size_t i, double before_run) {
  std::lock_guard<std::mutex> lock(mu_);
  CheckPlanned(i);
  Step& s = steps_[i];
  if (!(before_run >= 0 && before_run <= 1))
    throw std::invalid_argument("progress: step " + s.name + " finished with " + std::to_string(before_run) +
                                " of it done before this run");
  s.before = std::max(s.before, before_run);
  s.done = 1.0;
}

std::string RunProgress::name(size_t i) const {
  std::lock_guard<std::mutex> lock(mu_);
  CheckPlanned(i);
  return steps_[i].name;
}

size_t RunProgress::steps() const {
  std::lock_guard<std::mutex> lock(mu_);
  return steps_.size();
}

size_t RunProgress::finished_steps() const {
  std::lock_guard<std::mutex> lock(mu_);
  size_t n = 0;
  for (const Step& s : steps_) n += s.done >= 1.0;
  return n;
}

double RunProgress::DoneShare() const {
  std::lock_guard<std::mutex> lock(mu_);
  double done = 0, total = 0, steps_done = 0, counted = 0;
  for (const Step& s : steps_) {
    if (s.elsewhere) continue;
    ++counted;
    done += s.cost * s.done;
    total += s.cost;
    steps_done += s.done;
  }
  if (total > 0) return std::clamp(done / total, 0.0, 1.0);
  return counted == 0 ? 1.0 : steps_done / counted;
}

double RunProgress::EtaSeconds(double elapsed_seconds) const {
  std::lock_guard<std::mutex> lock(mu_);
  double done = 0, left = 0;
  for (const Step& s : steps_) {
    if (s.cached || s.elsewhere) continue;
    done += s.cost * (s.done - s.before);
    left += s.cost * (1.0 - s.done);
  }
  if (left <= 0) return 0;
  if (!(elapsed_seconds > 0) || done <= 0) return -1;
  return left * elapsed_seconds / done;
}

void PairProgress::Report(int side, int epoch_done, int epochs) {
  std::lock_guard<std::mutex> lock(mu_);
  if (side < 0 || side > 1 || epochs < 1 || epoch_done < 1 || epoch_done > epochs || (epochs_ != 0 && epochs != epochs_))
    throw std::invalid_argument("progress: pair step " + std::to_string(index_) + " reported side " + std::to_string(side) +
                                " at epoch " + std::to_string(epoch_done) + " of " + std::to_string(epochs) +
                                (epochs_ != 0 ? " (earlier of " + std::to_string(epochs_) + ")" : ""));
  epochs_ = epochs;
  if (before_[side] < 0) before_[side] = epoch_done - 1;
  epoch_[side] = std::max(epoch_[side], epoch_done);
  const double all = 2.0 * epochs_;
  progress_->Report(index_, (epoch_[0] + epoch_[1]) / all, (std::max(before_[0], 0) + std::max(before_[1], 0)) / all);
}

double PairProgress::BeforeShare() const {
  if (epochs_ == 0) return 1.0;  // no side trained in this run
  double before = 0;
  for (int k = 0; k < 2; ++k) before += before_[k] < 0 ? epochs_ : before_[k];
  return before / (2.0 * epochs_);
}

void PairProgress::Finish() {
  std::lock_guard<std::mutex> lock(mu_);
  progress_->Finish(index_, BeforeShare());
}

}  // namespace blocks::tools
