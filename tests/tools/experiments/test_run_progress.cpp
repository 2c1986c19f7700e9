// The whole-run progress of `blocks table` (tools/experiments/run_progress.h): steps counted, the ETA at this
// run's rate, cached and resumed work kept out of the rate.
#include "experiments/run_progress.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace test_run_progress {

using blocks::tools::PairProgress;
using blocks::tools::RunProgress;
using blocks::tools::StepOwner;

TEST(RunProgress, TheEtaIsTheCostLeftAtTheRateSoFar) {
  RunProgress p;
  const size_t a = p.Plan("a", 100, false);
  const size_t b = p.Plan("b", 300, false);
  EXPECT_EQ(p.steps(), 2u);
  EXPECT_LT(p.EtaSeconds(10), 0) << "unknown before any work is done";
  p.Finish(a);  // 100 core-seconds in 50 s: 2 per second, so the 300 left take 150 s
  EXPECT_DOUBLE_EQ(p.EtaSeconds(50), 150);
  EXPECT_EQ(p.finished_steps(), 1u);
  p.Report(b, 0.5);  // 250 done in 100 s; 150 left
  EXPECT_DOUBLE_EQ(p.EtaSeconds(100), 60);
  p.Report(b, 0.25);  // a share never goes back
  EXPECT_DOUBLE_EQ(p.EtaSeconds(100), 60);
  p.Finish(b);
  EXPECT_EQ(p.finished_steps(), 2u);
  EXPECT_EQ(p.EtaSeconds(200), 0);
  EXPECT_EQ(RunProgress().EtaSeconds(1), 0) << "nothing planned: nothing left";
}

TEST(RunProgress, CachedAndResumedWorkDoesNotCountTowardsTheRate) {
  RunProgress p;
  p.Plan("cached", 1000, true);
  const size_t r = p.Plan("resumed", 400, false);
  const size_t f = p.Plan("fresh", 200, false);
  EXPECT_EQ(p.finished_steps(), 1u) << "a cached step is done";
  // Half of `resumed` was done before this run; this run did a quarter more in 10 s (100
  // core-seconds): 10 per second, and 100 + 200 left.
  p.Report(r, 0.75, 0.5);
  EXPECT_DOUBLE_EQ(p.EtaSeconds(10), 30);
  p.Report(r, 1.0, 0.9);  // the earlier share is fixed by the first report
  EXPECT_DOUBLE_EQ(p.EtaSeconds(20), 20);
  p.Finish(f);
  EXPECT_EQ(p.EtaSeconds(30), 0);
}

// `table --step NAME`: the plan's other steps are another process's work; this run's share and
// ETA are its own step's (before, a 2-minute step showed "7% done, ETA 1h18m": the whole table's).
TEST(RunProgress, AnotherProcesssStepsStayOutOfThisRunsShareAndEta) {
  RunProgress p;
  p.Plan("done elsewhere", 1000, true, StepOwner::kElsewhere);
  p.Plan("running elsewhere", 500, false, StepOwner::kElsewhere);
  const size_t mine = p.Plan("mine", 100, false);
  EXPECT_EQ(p.steps(), 3u) << "the plan's steps are all counted";
  EXPECT_EQ(p.finished_steps(), 1u) << "and the one done elsewhere is done";
  EXPECT_DOUBLE_EQ(p.DoneShare(), 0);
  p.Report(mine, 0.5);  // 50 core-seconds in 10 s; 50 left
  EXPECT_DOUBLE_EQ(p.DoneShare(), 0.5);
  EXPECT_DOUBLE_EQ(p.EtaSeconds(10), 10);
  p.Finish(mine);
  EXPECT_DOUBLE_EQ(p.DoneShare(), 1);
  EXPECT_EQ(p.EtaSeconds(20), 0);
  RunProgress none;
  none.Plan("elsewhere", 0, false, StepOwner::kElsewhere);
  EXPECT_DOUBLE_EQ(none.DoneShare(), 1) << "nothing of this run's: all of it done";
}

TEST(RunProgress, BadReportsAreRefusedByName) {
  RunProgress p;
  const size_t a = p.Plan("m2-seed1", 10, false);
  try {
    p.Report(a, 1.5);
    FAIL() << "a share above 1 was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("m2-seed1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(p.Report(a, 0.5, 0.75), std::invalid_argument) << "more done before the run than in all";
  EXPECT_THROW(p.Report(7, 0.5), std::invalid_argument);
  EXPECT_THROW(p.Plan("nan", std::nan(""), false), std::invalid_argument);
  EXPECT_THROW(p.Plan("negative", -1, false), std::invalid_argument);
}

TEST(RunProgress, ReportsFromManyThreadsAreAllKept) {
  RunProgress p;
  std::vector<size_t> ids;
  for (int i = 0; i < 8; ++i) ids.push_back(p.Plan("s" + std::to_string(i), 1, false));
  std::vector<std::thread> threads;
  for (size_t id : ids)
    threads.emplace_back([&p, id] {
      for (int k = 1; k <= 1000; ++k) p.Report(id, k / 1000.0);
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(p.finished_steps(), 8u);
}

TEST(RunProgress, AStepFinishedWithAnEarlierShareKeepsItOutOfTheRate) {
  RunProgress p;
  const size_t a = p.Plan("a", 100, false);
  p.Plan("b", 100, false);
  p.Report(a, 0.5);  // this run's, as far as a report can tell
  p.Finish(a, 0.5);  // at its end: the first half was done before this run
  EXPECT_EQ(p.finished_steps(), 1u);
  EXPECT_DOUBLE_EQ(p.EtaSeconds(10), 20) << "50 core-seconds in 10 s, 100 left";
  EXPECT_THROW(p.Finish(a, 1.5), std::invalid_argument);
  EXPECT_THROW(p.Finish(5), std::invalid_argument);
  EXPECT_EQ(p.name(a), "a");
  EXPECT_THROW(p.name(2), std::invalid_argument);
}

TEST(PairProgress, ASideFinishedBeforeAResumeCountsAsEarlierWork) {
  RunProgress p;
  const size_t pair = p.Plan("m2-seed1", 200, false);
  const size_t next = p.Plan("m4-seed1", 200, false);
  PairProgress share(&p, pair);
  // Resumed: the source side had all 10 epochs, the target 4; this run trains the target's 6.
  for (int e = 5; e <= 10; ++e) share.Report(1, e, 10);
  EXPECT_EQ(p.finished_steps(), 0u) << "the source side's reports never came";
  share.Finish();
  EXPECT_EQ(p.finished_steps(), 1u);
  // This run did 6 of the 20 epochs, 60 core-seconds, in 30 s: the next 200 take 100 s.
  EXPECT_DOUBLE_EQ(p.EtaSeconds(30), 100);
  PairProgress fresh(&p, next);
  fresh.Report(0, 1, 2);
  fresh.Report(1, 1, 2);
  EXPECT_THROW(fresh.Report(2, 1, 2), std::invalid_argument) << "a third side";
  EXPECT_THROW(fresh.Report(0, 3, 2), std::invalid_argument) << "past the epochs";
  EXPECT_THROW(fresh.Report(0, 2, 4), std::invalid_argument) << "the epochs changed";
  fresh.Report(0, 2, 2);
  fresh.Report(1, 2, 2);
  fresh.Finish();
  EXPECT_EQ(p.finished_steps(), 2u);
  EXPECT_EQ(p.EtaSeconds(60), 0);
}

}  // namespace test_run_progress
