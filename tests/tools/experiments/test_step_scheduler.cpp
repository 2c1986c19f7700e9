// A plan's steps on one machine (tools/experiments/step_scheduler.h): dependencies, the cores as a limit that
// is also kept busy, the order, and the first error stopping the rest. The jobs stand in for
// trainers: a "pair" takes a turn per model on two threads, as TrainBaseline does.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <map>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "experiments/step_scheduler.h"

namespace test_step_scheduler {

using blocks::learn::CoreShare;
using blocks::learn::CoreTurn;
using blocks::learn::Quantity;
using blocks::tools::PlanStep;
using blocks::tools::RunPlanSteps;
using blocks::tools::WorkPlan;
using Clock = std::chrono::steady_clock;
using Job = std::function<void(CoreShare*)>;

WorkPlan Plan(const std::vector<std::tuple<std::string, double, std::vector<std::string>>>& steps) {
  WorkPlan p{"test", {}, {"assemble"}};
  for (const auto& [name, cost, depends] : steps) p.steps.push_back({name, depends, cost, false, {"run", name}});
  return p;
}

// What the jobs did, from their threads: when each model held a core, and how many held one at once.
struct Log {
  std::mutex mu;
  std::map<std::string, Clock::time_point> start, end;  // a model's ("step/source") turn
  std::vector<std::string> order;                        // models in the order they got a core
  int holding = 0, most = 0;
  void Begin(const std::string& model) {
    std::lock_guard<std::mutex> lock(mu);
    start[model] = Clock::now();
    order.push_back(model);
    most = std::max(most, ++holding);
  }
  void End(const std::string& model) {
    std::lock_guard<std::mutex> lock(mu);
    end[model] = Clock::now();
    --holding;
  }
};

// One model's training: its turn, `ms` of sleep, logged.
void Model(CoreShare* cores, Quantity q, const std::string& model, int ms, Log* log) {
  const CoreTurn turn(cores, q);
  log->Begin(model);
  std::this_thread::sleep_for(std::chrono::milliseconds(ms));
  log->End(model);
}

// A pair as TrainBaseline runs it with two threads: source and target at once, each with its turn.
Job Pair(const std::string& name, int source_ms, int target_ms, Log* log) {
  return [=](CoreShare* cores) {
    cores->Expect(2);
    std::thread target([&] { Model(cores, Quantity::kTarget, name + "/target", target_ms, log); });
    Model(cores, Quantity::kSource, name + "/source", source_ms, log);
    target.join();
  };
}

Job Single(const std::string& name, int ms, Log* log) {
  return [=](CoreShare* cores) { Model(cores, Quantity::kSource, name, ms, log); };
}

TEST(StepScheduler, AStepStartsOnlyOnceTheStepsItReadsAreDone) {
  Log log;
  const WorkPlan plan = Plan({{"a", 1, {}}, {"b", 1, {"a"}}, {"c", 1, {"b"}}, {"d", 1, {}}, {"e", 1, {"a", "d"}}});
  const std::vector<Job> jobs = {Single("a", 200, &log), Single("b", 20, &log), Single("c", 10, &log), Single("d", 250, &log),
                                 Single("e", 10, &log)};
  std::atomic<bool> cancel{false};
  RunPlanSteps(plan, jobs, 4, &cancel);
  ASSERT_EQ(log.order.size(), 5u);
  EXPECT_GE(log.start.at("b"), log.end.at("a"));
  EXPECT_GE(log.start.at("c"), log.end.at("b"));
  EXPECT_GE(log.start.at("e"), log.end.at("a"));
  EXPECT_GE(log.start.at("e"), log.end.at("d"));
  EXPECT_LT(log.start.at("d"), log.end.at("a"));  // with 4 cores the independent ones overlap
  EXPECT_FALSE(cancel.load());
}

TEST(StepScheduler, NoMoreModelsTrainAtOnceThanThereAreCoresAndTheCoresAreUsed) {
  for (const int cores : {1, 2, 3}) {
    Log log;
    WorkPlan plan = Plan({});
    std::vector<Job> jobs;
    for (int i = 0; i < 6; ++i) {
      plan.steps.push_back({"p" + std::to_string(i), {}, 1.0, false, {"run"}});
      jobs.push_back(Pair("p" + std::to_string(i), 15 + 5 * i, 25, &log));
    }
    std::atomic<bool> cancel{false};
    RunPlanSteps(plan, jobs, cores, &cancel);
    EXPECT_EQ(log.order.size(), 12u);
    EXPECT_EQ(log.most, cores) << cores << " cores";
  }
}

// The point of the scheduler: a pair whose source ends early frees a core, and the next step's
// model takes it while the pair's target still trains (one pair after the other, as `table` ran
// them before, would leave that core idle until the pair's end).
TEST(StepScheduler, ACoreAPairFreesGoesToTheNextStepBeforeThePairEnds) {
  Log log;
  const WorkPlan plan = Plan({{"uneven", 2, {}}, {"next", 1, {}}});
  const std::vector<Job> jobs = {Pair("uneven", 20, 600, &log), Pair("next", 50, 50, &log)};
  std::atomic<bool> cancel{false};
  RunPlanSteps(plan, jobs, 2, &cancel);
  EXPECT_LT(log.start.at("next/source"), log.end.at("uneven/target"));
  EXPECT_GE(log.start.at("next/source"), log.end.at("uneven/source"));
  EXPECT_EQ(log.most, 2);
}

// On one core the order is the scheduler's alone: the step heading the longest chain left first
// (its own cost and its dependents'), ties in plan order; a pair's two models one after the other
// (which first is the pair's threads' race, as in TrainBaseline).
TEST(StepScheduler, TheStepHeadingTheLongestChainGoesFirst) {
  Log log;
  // Chains: x 1 + 5 = 6, y 10, z 5 (after x), w 6 (a tie with x, later in the plan), v 2.
  const WorkPlan plan = Plan({{"x", 1, {}}, {"y", 10, {}}, {"z", 5, {"x"}}, {"w", 6, {}}, {"v", 2, {}}});
  const std::vector<Job> jobs = {Single("x", 5, &log), Single("y", 5, &log), Single("z", 5, &log), Pair("w", 5, 5, &log),
                                 Single("v", 5, &log)};
  std::atomic<bool> cancel{false};
  RunPlanSteps(plan, jobs, 1, &cancel);
  ASSERT_EQ(log.order.size(), 6u);
  if (log.order[2] == "w/target") std::swap(log.order[2], log.order[3]);
  const std::vector<std::string> want = {"y", "x", "w/source", "w/target", "z", "v"};
  EXPECT_EQ(log.order, want);

  // Steps the plan found done go first, in plan order, whatever their chains.
  Log again;
  WorkPlan resumed = plan;
  resumed.steps[4].done = true;  // v
  resumed.steps[2].done = true;  // z
  std::vector<std::string> ran;
  std::vector<Job> checks = jobs;
  checks[2] = [&](CoreShare*) { ran.push_back("z (cached)"); };
  checks[4] = [&](CoreShare*) { ran.push_back("v (cached)"); };
  for (const size_t i : {0u, 1u, 3u}) checks[i] = [&, i](CoreShare* cores) {
    const CoreTurn turn(cores, Quantity::kSource);
    ran.push_back(resumed.steps[i].name);
  };
  RunPlanSteps(resumed, checks, 1, &cancel);
  // z reads x, so it waits for it; v goes first. Then y (chain 10), w (6), x (1: z is done).
  const std::vector<std::string> want_resumed = {"v (cached)", "y", "w", "x", "z (cached)"};
  EXPECT_EQ(ran, want_resumed);
}

TEST(StepScheduler, TheFirstErrorStopsTheRestAndIsRethrown) {
  Log log;
  std::atomic<int> started_after{0};
  std::atomic<bool> saw_cancel{false};
  std::string waiting_error;
  // On 2 cores: "fails" throws while "long"'s source trains and its target waits for a core. The
  // source stops when it sees the cancel flag (as a trainer's next report does), the waiting
  // target is refused its core, and neither "after" (it reads "fails") nor "later" (it reads
  // "long") starts.
  const WorkPlan plan = Plan({{"long", 10, {}}, {"fails", 9, {}}, {"after", 8, {"fails"}}, {"later", 1, {"long"}}});
  std::atomic<bool> cancel{false};
  const std::vector<Job> jobs = {
      [&](CoreShare* cores) {
        std::thread target;
        {
          const CoreTurn turn(cores, Quantity::kSource);
          // The target asks once both cores are held.
          target = std::thread([&] {
            try {
              Model(cores, Quantity::kTarget, "long/target", 1, &log);
            } catch (const std::runtime_error& e) {
              waiting_error = e.what();
            }
          });
          const auto t0 = Clock::now();
          while (!cancel.load() && Clock::now() - t0 < std::chrono::seconds(20))
            std::this_thread::sleep_for(std::chrono::milliseconds(2));
          saw_cancel = cancel.load();
        }
        target.join();
        throw std::runtime_error("long: stopped");
      },
      [&](CoreShare* cores) {
        const CoreTurn turn(cores, Quantity::kSource);
        std::this_thread::sleep_for(std::chrono::milliseconds(30));
        throw std::runtime_error("fails: the model file is unwritable");
      },
      [&](CoreShare*) { ++started_after; },
      [&](CoreShare*) { ++started_after; }};
  try {
    RunPlanSteps(plan, jobs, 2, &cancel);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "fails: the model file is unwritable");
  }
  EXPECT_TRUE(cancel.load());
  EXPECT_TRUE(saw_cancel.load());
  EXPECT_EQ(waiting_error, "long: not started, another step failed");
  EXPECT_EQ(started_after.load(), 0);
  EXPECT_TRUE(log.order.empty());
}

TEST(StepScheduler, AStepNotRunHereCountsAsDoneAndBadArgumentsAreRefused) {
  Log log;
  const WorkPlan plan = Plan({{"elsewhere", 5, {}}, {"here", 1, {"elsewhere"}}});
  std::atomic<bool> cancel{false};
  RunPlanSteps(plan, {Job{}, Single("here", 1, &log)}, 2, &cancel);
  EXPECT_EQ(log.order, std::vector<std::string>{"here"});
  const auto message = [&](int cores, size_t n) {
    try {
      RunPlanSteps(plan, std::vector<Job>(n), cores, &cancel);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message(0, 2), "cores must be at least 1 (got 0)");
  EXPECT_EQ(message(2, 1), "a job per step: 1 jobs for 2 steps");
}

}  // namespace test_step_scheduler
