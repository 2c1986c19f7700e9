// The project's own regression test, as a user's CI keeps one: a quick `auto` model (3 epochs,
// seed 1, 2 threads; results are reproducible given seed and thread count) is trained afresh,
// scored on dev in physics, and gated against the committed baseline_dev.json with `blocks compare
// --fail-if-worse` (its default figures: source and target mean, placement mean, success). A change
// that makes this model worse fails ctest; the same gate must fail on the run's predictions shifted
// by 1.5 block lengths, so the test can fail. BLOCKS_REGRESSION_UPDATE=1 rewrites the baseline from
// the fresh run (after a deliberate change of the model's figures; say so in the commit).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_run.h"
#include "data_dir.h"

namespace test_regression {

namespace fs = std::filesystem;
using blocks::testing::Blocks;
using blocks::testing::CliRun;
using nlohmann::json;

constexpr double kShiftM = 1.5 * 0.1524;  // 1.5 block lengths

std::string DataFlag() { return " --data " + blocks::testing::DataDir().string(); }

TEST(Regression, AQuickAutoModelIsNotWorseThanTheCommittedBaseline) {
  const fs::path baseline = fs::path(BLOCKS_REGRESSION_DIR) / "baseline_dev.json";
  const fs::path dir = blocks::testing::FreshTemp("blocks_regression_", "run");
  fs::create_directories(dir);
  const fs::path models = dir / "auto", preds = dir / "p.jsonl", fresh = dir / "fresh", worse = dir / "worse";
  CliRun r = Blocks("train auto --epochs 3 --seed 1 --threads 2 --out " + models.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  r = Blocks("eval --split dev --models " + models.string() + " --predictions-out " + preds.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  r = Blocks("score --split dev --physics --jobs 2 --predictions " + preds.string() + " --out " + fresh.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  if (const char* update = std::getenv("BLOCKS_REGRESSION_UPDATE"); update != nullptr && std::string(update) == "1") {
    json j = json::parse(std::ifstream(fresh / "score.json"));
    j["predictions"] = "p.jsonl";  // (a temporary path otherwise)
    std::ofstream(baseline) << j.dump() << "\n";
  }
  ASSERT_TRUE(fs::exists(baseline)) << baseline << " is missing: run this test with BLOCKS_REGRESSION_UPDATE=1";
  // The fresh run against the baseline: not worse.
  r = Blocks("compare " + baseline.string() + " " + fresh.string() + " --fail-if-worse");
  EXPECT_EQ(r.code, 0) << "the quick auto model is worse than tests/regression/baseline_dev.json:\n" << r.output;
  EXPECT_NE(r.output.find("placement mean: "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("success: "), std::string::npos) << r.output;
  // The same run made worse: its predictions moved by 1.5 block lengths fail the gate.
  {
    std::ifstream in(preds);
    std::ofstream out(dir / "worse.jsonl");
    for (std::string line; std::getline(in, line);) {
      json j = json::parse(line);
      for (const char* k : {"source", "target", "grasp"})
        if (j.contains(k)) j[k][0] = j[k][0].get<double>() + kShiftM;
      out << j.dump() << "\n";
    }
  }
  r = Blocks("score --split dev --physics --jobs 2 --predictions " + (dir / "worse.jsonl").string() + " --out " + worse.string() +
             DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  r = Blocks("compare " + baseline.string() + " " + worse.string() + " --fail-if-worse");
  EXPECT_EQ(r.code, 1) << "the gate let predictions shifted by 1.5 block lengths pass:\n" << r.output;
  EXPECT_NE(r.output.find(": FAIL"), std::string::npos) << r.output;
  fs::remove_all(dir);
}

}  // namespace test_regression
