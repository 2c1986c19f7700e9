#include "run_progress.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace blocks::tools {

size_t RunProgress::Plan(std::string name, double cost_core_seconds, bool cached) {
  if (!std::isfinite(cost_core_seconds) || cost_core_seconds < 0)
    throw std::invalid_argument("progress: step " + name + " has cost " + std::to_string(cost_core_seconds));
  std::lock_guard<std::mutex> lock(mu_);
  steps_.push_back({std::move(name), cost_core_seconds, cached, cached ? 1.0 : 0.0});
  return steps_.size() - 1;
}

void RunProgress::Report(size_t i, double fraction, double before_run) {
  std::lock_guard<std::mutex> lock(mu_);
  if (i >= steps_.size())
    throw std::invalid_argument("progress: step " + std::to_string(i) + " of " + std::to_string(steps_.size()));
  Step& s = steps_[i];
  if (!(fraction >= 0 && fraction <= 1) || !(before_run >= 0 && before_run <= fraction))
    throw std::invalid_argument("progress: step " + s.name + " reported " + std::to_string(fraction) + " done, " +
                                std::to_string(before_run) + " of it before this run");
  // The share done before this run is known only while none of this run's is recorded.
  if (s.done <= s.before) s.before = std::max(s.before, before_run);
  s.done = std::max(s.done, fraction);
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

double RunProgress::EtaSeconds(double elapsed_seconds) const {
  std::lock_guard<std::mutex> lock(mu_);
  double done = 0, left = 0;
  for (const Step& s : steps_) {
    if (s.cached) continue;
    done += s.cost * (s.done - s.before);
    left += s.cost * (1.0 - s.done);
  }
  if (left <= 0) return 0;
  if (!(elapsed_seconds > 0) || done <= 0) return -1;
  return left * elapsed_seconds / done;
}

}  // namespace blocks::tools
