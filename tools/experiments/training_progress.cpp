#include "experiments/training_progress.h"

#include <cstdio>
#include <stdexcept>

namespace blocks::tools {

TrainingProgress::TrainingProgress(std::FILE* out) : line_(out, "", 0), start_(std::chrono::steady_clock::now()) {}

size_t TrainingProgress::Plan(std::string name, double cost_core_seconds, bool cached, StepOwner owner) {
  return run_.Plan(std::move(name), cost_core_seconds, cached, owner);
}

void TrainingProgress::Status(const std::string& job, const std::string& text) {
  if (text.empty())
    status_.erase(job);
  else
    status_[job] = text;
  Report();
}

void TrainingProgress::Report() {
  std::string text;
  for (const auto& [job, s] : status_) text += (text.empty() ? "" : " | ") + job + " " + s;
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  line_.Update(run_.DoneShare(), run_.EtaSeconds(elapsed), text);
}

void TrainingProgress::ThrowIfStopped() const {
  if (stop_ != nullptr && stop_->load())
    throw std::runtime_error("stopped: another step failed (the checkpoints resume this one)");
}

learn::ProgressFn TrainingProgress::PairSink(size_t index, const std::string& label) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    pairs_[index] = std::make_unique<PairProgress>(&run_, index);
    labels_[index] = label;
  }
  return [this, index, label](const learn::ProgressEvent& ev) {
    ThrowIfStopped();
    std::lock_guard<std::mutex> lock(mu_);
    pairs_.at(index)->Report(static_cast<int>(ev.predicts), ev.record.epoch, ev.epochs);
    char text[128];
    std::snprintf(text, sizeof text, "epoch %d/%d dev mean %.2f%s", ev.record.epoch, ev.epochs, ev.record.dev_mean,
                  ev.improved ? "*" : "");
    Status(label + " " + learn::QuantityName(ev.predicts), text);
  };
}

learn::RegionProgressFn TrainingProgress::RegionSink(size_t index, const std::string& label) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    pairs_[index] = std::make_unique<PairProgress>(&run_, index);
    labels_[index] = label;
  }
  return [this, index, label](learn::Quantity q, const learn::RegionEpoch& e, int epochs, double) {
    ThrowIfStopped();
    std::lock_guard<std::mutex> lock(mu_);
    pairs_.at(index)->Report(static_cast<int>(q), e.epoch, epochs);
    char text[128];
    std::snprintf(text, sizeof text, "epoch %d/%d dev top-1 %.3f", e.epoch, epochs, e.dev_accuracy);
    Status(label + " " + learn::QuantityName(q), text);
  };
}

void TrainingProgress::GroundingStep(size_t index, const std::string& label, double done, double before_run,
                                     const std::string& status) {
  std::lock_guard<std::mutex> lock(mu_);
  labels_[index] = label;
  run_.Report(index, done, before_run);
  Status(label, status);
}

void TrainingProgress::Finish(size_t index) {
  std::lock_guard<std::mutex> lock(mu_);
  if (const auto p = pairs_.find(index); p != pairs_.end()) {
    p->second->Finish();
    pairs_.erase(p);
  }
  run_.Finish(index);
  if (const auto l = labels_.find(index); l != labels_.end()) {
    for (auto it = status_.begin(); it != status_.end();)
      it = it->first == l->second || it->first.rfind(l->second + " ", 0) == 0 ? status_.erase(it) : std::next(it);
    labels_.erase(l);
  }
  Report();
}

void TrainingProgress::StepStarts(size_t index, const std::string& what, bool cached, double elapsed_seconds) {
  const std::string counter = "[" + std::to_string(index + 1) + "/" + std::to_string(run_.steps()) + "] " + what;
  if (cached) {
    Say(counter + ": cached");
    Finish(index);
    return;
  }
  Say(counter + ": training (" + std::to_string(run_.finished_steps()) + "/" + std::to_string(run_.steps()) +
      " steps done, training ETA " + FormatDuration(run_.EtaSeconds(elapsed_seconds)) + ")");
}

void TrainingProgress::Say(const std::string& line) {
  std::lock_guard<std::mutex> lock(mu_);
  line_.Say(line);
}

void TrainingProgress::End() {
  std::lock_guard<std::mutex> lock(mu_);
  line_.Finish();
}

}  // namespace blocks::tools
