// The test ledger: concurrent appends land whole (one O_APPEND write per line), and a recipe's
// earlier reads are counted by its models' fingerprints.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "cli_run.h"
#include "experiments/test_ledger.h"

namespace blocks::tools {
namespace test_ledger {

namespace fs = std::filesystem;

TEST(TestLedger, ConcurrentAppendsLandWholeAndAreCountedByFingerprint) {
  const fs::path dir = blocks::testing::FreshTemp("blocks_ledger_", "runs");
  fs::create_directories(dir / "m2-seed1");
  fs::create_directories(dir / "m5-seed1");
  const char* argv[] = {"blocks", "eval", "--models", "it's here"};
  SetCommandLine(4, argv);
  EXPECT_EQ(CommandLine(), "blocks eval --models 'it'\\''s here'");
  EXPECT_EQ(TestLedgerFile(dir / "m2-seed1" / ""), dir / kTestLedgerName) << "a trailing slash names the same folder";
  // Lines far longer than a pipe's atomic size (4 KiB), from several threads at once.
  nlohmann::json rows = nlohmann::json::array();
  for (int i = 0; i < 300; ++i) rows.push_back(LedgerRow("row " + std::to_string(i), {.mean = 1.5, .median = 1.25}, {.mean = 2, .median = 3}));
  constexpr int kThreads = 6, kEach = 20;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t)
    threads.emplace_back([&, t] {
      for (int k = 0; k < kEach; ++k)
        AppendTestLedger({{dir / (t % 2 == 0 ? "m2-seed1" : "m5-seed1"), t % 2 == 0 ? "source=1,target=2" : "source=3,target=4"}}, rows);
    });
  for (auto& t : threads) t.join();
  const fs::path ledger = dir / kTestLedgerName;
  std::ifstream in(ledger);
  std::string line;
  int lines = 0;
  while (std::getline(in, line)) {
    ++lines;
    const auto j = nlohmann::json::parse(line);  // throws on a torn or interleaved line
    EXPECT_EQ(j["rows"].size(), 300u);
    EXPECT_EQ(j["command"], CommandLine());
  }
  EXPECT_EQ(lines, kThreads * kEach);
  EXPECT_GT(fs::file_size(ledger), size_t{kThreads * kEach} * 4096);
  EXPECT_EQ(CountTestReads(ledger, {"source=1,target=2"}), kThreads / 2 * kEach);
  EXPECT_EQ(CountTestReads(ledger, {"source=1,target=2", "source=3,target=4"}), kThreads * kEach);
  EXPECT_EQ(CountTestReads(ledger, {"source=9,target=9"}), 0);
  EXPECT_EQ(CountTestReads(dir / "none.jsonl", {"source=1,target=2"}), 0) << "no ledger: never read";
  std::ofstream(ledger, std::ios::app) << "{\"models\": [\n";
  try {
    CountTestReads(ledger, {"x"});
    ADD_FAILURE() << "a torn line was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(ledger.string() + ":" + std::to_string(lines + 1) + ": not a test-ledger line"), std::string::npos)
        << e.what();
  }
  // A folder that cannot hold a ledger is named.
  try {
    AppendTestLedger({{"/proc/m2", "f"}}, rows);
    ADD_FAILURE() << "wrote into /proc";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/proc/test_ledger.jsonl: cannot open the test ledger"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

}  // namespace test_ledger
}  // namespace blocks::tools
