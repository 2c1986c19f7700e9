#include "experiments/step_scheduler.h"

#include <condition_variable>
#include <exception>
#include <map>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <tuple>

namespace blocks::tools {

namespace {

class Scheduler {
 public:
  Scheduler(const WorkPlan& plan, const std::vector<std::function<void(learn::CoreShare*)>>& jobs, int cores,
            std::atomic<bool>* cancel)
      : plan_(plan), jobs_(jobs), cancel_(cancel), chain_(ChainCosts(plan)), free_(cores),
        state_(plan.steps.size(), State::kNotStarted), settled_(plan.steps.size(), false), promised_(plan.steps.size(), 0),
        held_back_(plan.steps.size(), 0) {
    for (size_t i = 0; i < plan.steps.size(); ++i) {
      index_[plan.steps[i].name] = i;
      if (!jobs[i]) state_[i] = State::kDone;
    }
  }

  void Run() {
    std::vector<std::thread> threads;
    {
      std::unique_lock<std::mutex> lock(mu_);
      for (;;) {
        size_t next = plan_.steps.size();
        cv_.wait(lock, [&] {
          if (failed_ || AllDone()) return true;
          // The step started last has said how many models it trains (or ended), and a core would idle.
          if (settling_ > 0 || free_ - static_cast<int>(waiting_.size()) - promised_all_ <= 0) return false;
          next = NextReady();
          return next < plan_.steps.size();
        });
        if (failed_ || AllDone()) break;
        state_[next] = State::kRunning;
        ++settling_;
        threads.emplace_back([this, next] { RunStep(next); });
      }
    }
    for (std::thread& t : threads) t.join();
    if (error_) std::rethrow_exception(error_);
  }

 private:
  enum class State { kNotStarted, kRunning, kDone };
  // Lower first: the models of the step that heads the longest chain left, then plan order, then
  // the source before the target.
  using Key = std::tuple<double, size_t, int>;

  class StepShare : public learn::CoreShare {
   public:
    StepShare(Scheduler* s, size_t step) : s_(s), step_(step) {}
    void Expect(int models) override { s_->Expect(step_, models); }
    void Take(learn::Quantity q) override { s_->Take(step_, q); }
    void Give(learn::Quantity) override { s_->Give(step_); }

   private:
    Scheduler* s_;
    size_t step_;
  };

  bool AllDone() const {
    for (State s : state_)
      if (s != State::kDone) return false;
    return true;
  }

  // Steps the plan found done first (their jobs only check the cache, and a cache of another
  // recipe is refused before hours of training), then the step heading the longer chain.
  bool Before(size_t a, size_t b) const {
    if (plan_.steps[a].done != plan_.steps[b].done) return plan_.steps[a].done;
    return chain_[a] > chain_[b];
  }

  // (mu_ held) The step not started, its dependencies done, that comes first (Before), or steps.size().
  size_t NextReady() const {
    size_t best = plan_.steps.size();
    for (size_t i = 0; i < plan_.steps.size(); ++i) {
      if (state_[i] != State::kNotStarted) continue;
      bool ready = true;
      for (const std::string& d : plan_.steps[i].depends) ready = ready && state_[index_.at(d)] == State::kDone;
      if (!ready) continue;
      if (best == plan_.steps.size() || Before(i, best)) best = i;
    }
    return best;
  }

  void RunStep(size_t i) {
    StepShare share(this, i);
    std::exception_ptr error;
    try {
      jobs_[i](&share);
    } catch (...) {
      error = std::current_exception();
    }
    std::lock_guard<std::mutex> lock(mu_);
    Settle(i);
    promised_all_ -= promised_[i];  // models it announced and never asked for (one that failed first)
    promised_[i] = 0;
    free_ += held_back_[i];
    held_back_[i] = 0;
    state_[i] = State::kDone;
    if (error && !failed_) {
      failed_ = true;
      error_ = error;
      cancel_->store(true);
    }
    cv_.notify_all();
  }

  // (mu_ held) The step has said what it needs, or ended.
  void Settle(size_t step) {
    if (settled_[step]) return;
    settled_[step] = true;
    --settling_;
  }

  void Expect(size_t step, int models) {
    std::lock_guard<std::mutex> lock(mu_);
    Settle(step);
    promised_[step] += models;
    promised_all_ += models;
    cv_.notify_all();
  }

  void Take(size_t step, learn::Quantity q) {
    std::unique_lock<std::mutex> lock(mu_);
    if (!settled_[step]) {  // a job that did not announce its models: this one
      Settle(step);
      ++promised_[step];
      ++promised_all_;
    }
    if (promised_[step] > 0) {  // now waiting, no longer only announced
      --promised_[step];
      --promised_all_;
    }
    const Key key{-chain_[step], step, static_cast<int>(q)};
    waiting_.insert(key);
    cv_.wait(lock, [&] { return failed_ || (free_ > 0 && *waiting_.begin() == key); });
    waiting_.erase(key);
    cv_.notify_all();  // the next waiting model, or the starter, looks again
    if (failed_) throw std::runtime_error(plan_.steps[step].name + ": not started, another step failed");
    --free_;
  }

  void Give(size_t step) {
    std::lock_guard<std::mutex> lock(mu_);
    // A turn given up while an exception leaves the model's training is kept from the others until
    // the step's job has ended (and its error is recorded): no step starts on the core of a
    // failing one.
    if (std::uncaught_exceptions() > 0)
      ++held_back_[step];
    else
      ++free_;
    cv_.notify_all();
  }

  const WorkPlan& plan_;
  const std::vector<std::function<void(learn::CoreShare*)>>& jobs_;
  std::atomic<bool>* cancel_;
  const std::vector<double> chain_;  // ChainCosts: each step's longest chain of steps left, itself included
  std::map<std::string, size_t> index_;
  std::mutex mu_;
  std::condition_variable cv_;
  int free_;              // cores no model holds
  int settling_ = 0;      // steps started that have neither said how many models they train nor ended
  int promised_all_ = 0;  // models announced (Expect) that have not asked for a core yet
  std::vector<State> state_;
  std::vector<bool> settled_;
  std::vector<int> promised_;   // per step, its part of promised_all_
  std::vector<int> held_back_;  // per step, turns given up by models that threw (Give)
  std::set<Key> waiting_;  // models waiting for a core
  bool failed_ = false;
  std::exception_ptr error_;
};

}  // namespace

void RunPlanSteps(const WorkPlan& plan, const std::vector<std::function<void(learn::CoreShare*)>>& jobs, int cores,
                  std::atomic<bool>* cancel) {
  if (cores < 1) throw std::invalid_argument("cores must be at least 1 (got " + std::to_string(cores) + ")");
  if (jobs.size() != plan.steps.size())
    throw std::invalid_argument("a job per step: " + std::to_string(jobs.size()) + " jobs for " +
                                std::to_string(plan.steps.size()) + " steps");
  Scheduler(plan, jobs, cores, cancel).Run();  // (ChainCosts, in its constructor, checks the plan)
}

}  // namespace blocks::tools
