// Progress a log file can hold: to a file, training reports whole lines (one per 5% of the run or
// 30 s, each with the whole run's ETA, never a '\r'); on a terminal, one line redrawn in place that
// holds both sides of a pair, so they no longer overwrite each other; `demo` shows one run's share
// and ETA from its first model to its last.
#include <gtest/gtest.h>
#include <pty.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "cli_run.h"
#include "data_dir.h"
#include "fixture_dir.h"
#include "common/progress.h"
#include "experiments/training_progress.h"

namespace test_progress_log {

namespace fs = std::filesystem;
using blocks::tools::TrainingProgress;

std::string ReadAll(std::FILE* f) {
  std::fflush(f);
  std::rewind(f);
  std::string s;
  char buf[4096];
  for (size_t n; (n = std::fread(buf, 1, sizeof buf, f)) > 0;) s.append(buf, n);
  return s;
}

std::vector<std::string> Lines(const std::string& s) {
  std::vector<std::string> out;
  size_t pos = 0;
  for (size_t end; (end = s.find('\n', pos)) != std::string::npos; pos = end + 1) out.push_back(s.substr(pos, end - pos));
  return out;
}

// The percentages of the progress lines ("35% done, ETA 1m05s: ...") among `lines`.
std::vector<int> Percents(const std::vector<std::string>& lines) {
  std::vector<int> out;
  const std::regex progress(R"(^ *(\d+)% done, ETA ([0-9hms]+|\?)(: .*)?$)");
  std::smatch m;
  for (const auto& l : lines)
    if (std::regex_match(l, m, progress)) out.push_back(std::stoi(m[1]));
  return out;
}

blocks::learn::ProgressEvent Epoch(blocks::learn::Quantity q, int epoch, int epochs) {
  blocks::learn::ProgressEvent ev;
  ev.predicts = q;
  ev.record.epoch = epoch;
  ev.record.dev_mean = 2.5;
  ev.epochs = epochs;
  return ev;
}

TEST(ProgressLog, AFileGetsAWholeLinePerFivePercentWithoutCarriageReturns) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    blocks::tools::ProgressLine line(f, "", 0);
    for (int k = 0; k <= 1000; ++k) line.Update(k / 1000.0, 10.0 * (1000 - k) / 1000, "step " + std::to_string(k));
    line.Finish();
  }
  const std::string out = ReadAll(f);
  std::fclose(f);
  EXPECT_EQ(out.find('\r'), std::string::npos);
  const std::vector<int> p = Percents(Lines(out));
  ASSERT_EQ(p.size(), Lines(out).size()) << out;
  ASSERT_EQ(p.size(), 21u) << "0%, 5%, ..., 100%:\n" << out;
  for (size_t i = 0; i < p.size(); ++i) EXPECT_EQ(p[i], static_cast<int>(5 * i));
}

// Two sides of a pair reporting from two threads, as TrainBaseline's do with --threads 2.
void TrainTwoSides(TrainingProgress* progress, size_t step, int epochs) {
  const auto sink = progress->PairSink(step, "M2");
  std::thread other([&] {
    for (int e = 1; e <= epochs; ++e) sink(Epoch(blocks::learn::Quantity::kTarget, e, epochs));
  });
  for (int e = 1; e <= epochs; ++e) sink(Epoch(blocks::learn::Quantity::kSource, e, epochs));
  other.join();
  progress->Finish(step);
}

TEST(ProgressLog, TwoPairsInALogShareOneRunOfLinesWithTheRunsShare) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    TrainingProgress progress(f);
    const size_t a = progress.Plan("first pair", 100, false), b = progress.Plan("second pair", 300, false);
    TrainTwoSides(&progress, a, 40);
    progress.Say("a message between the pairs");
    TrainTwoSides(&progress, b, 40);
    progress.End();
  }
  const std::string out = ReadAll(f);
  std::fclose(f);
  EXPECT_EQ(out.find('\r'), std::string::npos) << out;
  const std::vector<std::string> lines = Lines(out);
  const std::vector<int> p = Percents(lines);
  ASSERT_EQ(p.size() + 1, lines.size()) << "every line but the message is a progress line:\n" << out;
  ASSERT_EQ(p.size(), 21u) << out;
  for (size_t i = 0; i < p.size(); ++i) {
    // The first report past each 5% (the second pair's epochs are 15/16 of a percent).
    EXPECT_GE(p[i], static_cast<int>(5 * i)) << "one run's share, not each pair's:\n" << out;
    EXPECT_LT(p[i], static_cast<int>(5 * i + 5)) << out;
  }
  EXPECT_NE(out.find("M2 source epoch"), std::string::npos) << out;
}

TEST(ProgressLog, OnATerminalTheTwoSidesShareOneRedrawnLine) {
  int master = -1, slave = -1;
  ASSERT_EQ(::openpty(&master, &slave, nullptr, nullptr, nullptr), 0);
  std::FILE* tty = ::fdopen(slave, "w");
  ASSERT_NE(tty, nullptr);
  std::string seen;
  std::thread reader([&] {
    char buf[4096];
    for (ssize_t n; (n = ::read(master, buf, sizeof buf)) > 0;) seen.append(buf, static_cast<size_t>(n));
  });
  {
    TrainingProgress progress(tty);
    const size_t a = progress.Plan("pair", 1, false);
    const auto sink = progress.PairSink(a, "M2");
    sink(Epoch(blocks::learn::Quantity::kSource, 1, 3));
    sink(Epoch(blocks::learn::Quantity::kTarget, 1, 3));
    sink(Epoch(blocks::learn::Quantity::kSource, 2, 3));
    progress.End();
  }
  std::fclose(tty);  // the reader sees the end
  reader.join();
  ::close(master);
  // Every redraw starts with "\r[" (the terminal turns the last '\n' into "\r\n"); the last holds both
  // sides' latest epochs.
  const size_t last = seen.rfind("\r[");
  ASSERT_NE(last, std::string::npos) << seen;
  const std::string line = seen.substr(last);
  EXPECT_NE(line.find("M2 source epoch 2/3"), std::string::npos) << line;
  EXPECT_NE(line.find("M2 target epoch 1/3"), std::string::npos) << line;
  EXPECT_NE(line.find("ETA"), std::string::npos) << line;
}

// The real thing: `demo` trains its four models (tiny here) with its output in a file.
TEST(ProgressLog, ADemoLogHasOneLinePerStepAndOneEtaForTheWholeDemo) {
  const fs::path dir = blocks::testing::FreshTemp("blocks_progress_", "demo"), log = dir / "demo.log";
  fs::create_directories(dir);
  const auto start = std::chrono::steady_clock::now();
  const blocks::testing::CliRun r = blocks::testing::RunShell(
      std::string(BLOCKS_BINARY) + " demo --baseline-epochs 1 --advice-epochs 1 --auto-epochs 1 --grounding-steps 2000 --episodes 0" +
      " --cache " + (dir / "models").string() + " --out " + (dir / "out").string() +
      " --data " + blocks::testing::DataDir().string() + " > " + log.string() + " 2>&1");
  std::FILE* f = std::fopen(log.c_str(), "r");
  ASSERT_NE(f, nullptr);
  const std::string out = ReadAll(f);
  std::fclose(f);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_EQ(r.code, 0) << out;
  EXPECT_EQ(out.find('\r'), std::string::npos) << out;
  const std::vector<int> p = Percents(Lines(out));
  ASSERT_GE(p.size(), 5u) << out;
  EXPECT_LE(p.size(), 21u + static_cast<size_t>(seconds / 30)) << "a line per 5% (and one per 30 s without):\n" << out;
  EXPECT_LE(p.front(), 15) << "the first line at the first epoch of M2's side (half of M2's share, a sixth of the demo's cost):\n" << out;
  EXPECT_EQ(p.back(), 100) << out;
  for (size_t i = 1; i < p.size(); ++i) EXPECT_GE(p[i], p[i - 1]) << "one share for the whole demo, never restarting:\n" << out;
  // (the grounding model is named by its file, demo-m5/restrictive, as the table names its own)
  for (const char* job : {"M2 source", "restrictive step", "M5 target", "auto source"})
    EXPECT_NE(out.find(job), std::string::npos) << job << "\n" << out;
  fs::remove_all(dir);
}

}  // namespace test_progress_log
