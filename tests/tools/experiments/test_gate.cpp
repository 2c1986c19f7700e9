// `blocks compare --fail-if-worse`, the regression gate, end to end: worse models exit 1 (shifted
// predictions, a 1-epoch model against a longer-trained one, placement paired per instruction from
// two physics runs), the same file and predictions jittered by 1e-9 m exit 0 and are never starred,
// mismatched files and bad flags exit 2 with nothing written; the success rate is reported and paired.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_run.h"
#include "data_dir.h"
#include "fixture_dir.h"
#include "blocks/learn/data.h"

namespace test_gate {

namespace fs = std::filesystem;
using blocks::testing::Blocks;
using blocks::testing::CliRun;
using nlohmann::json;

constexpr double kBlock = 0.1524;  // m

std::string DataFlag() { return " --data " + blocks::testing::DataDir().string(); }
fs::path Temp(const std::string& name) { return blocks::testing::FreshTemp("blocks_gate_", name); }

json ReadJson(const fs::path& p) {
  std::ifstream in(p);
  return json::parse(in);
}

// A model trained for `epochs` (`train auto`: a few epochs already give a usable source), its dev
// predictions and eval --json, once per test binary.
fs::path Trained(int epochs) {
  return blocks::testing::CachedFixture("gate_auto_" + std::to_string(epochs), [&](const fs::path& d) {
    CliRun r = Blocks("train auto --epochs " + std::to_string(epochs) + " --seed 1 --threads 2 --out " + (d / "m").string() + DataFlag());
    ASSERT_EQ(r.code, 0) << r.output;
    r = Blocks("eval --split dev --models " + (d / "m").string() + " --json " + (d / "eval.json").string() + " --predictions-out " +
               (d / "p.jsonl").string() + DataFlag());
    ASSERT_EQ(r.code, 0) << r.output;
  });
}

// Predictions of a close model, made from the gold: the gold source (the right block is grasped)
// and the gold target moved by a third of a block length, so that most moves succeed in physics.
fs::path NearGold(const std::string& name) {
  const fs::path out = Temp(name);
  const blocks::learn::Split dev = blocks::learn::LoadSplit(blocks::testing::DataDir(), "dev");
  std::ofstream o(out);
  for (size_t i = 0; i < dev.examples.size(); ++i) {
    const auto& ex = dev.examples[i];
    const double dz = (i % 2 == 0 ? 1 : -1) * kBlock / 3;
    o << json{{"split", "dev"}, {"index", i}, {"source", {ex.source.x(), ex.source.y(), ex.source.z()}},
              {"target", {ex.target.x(), ex.target.y(), ex.target.z() + dz}}}.dump() << "\n";
  }
  return out;
}

// The predictions file with every point moved by dx metres in x (kept: `every`-th line only).
fs::path Shifted(const fs::path& preds, double dx, const std::string& name, int every = 1) {
  const fs::path out = Temp(name);
  std::ifstream in(preds);
  std::ofstream o(out);
  std::string line;
  for (int i = 0; std::getline(in, line); ++i) {
    if (i % every != 0) continue;
    json j = json::parse(line);
    for (const char* k : {"source", "target", "grasp"})
      if (j.contains(k)) j[k][0] = j[k][0].get<double>() + dx;
    o << j.dump() << "\n";
  }
  return out;
}

// The predictions file with every point moved `by` metres away from its gold point: every error
// grows by the same tiny amount, which a bootstrap alone would call a difference beyond doubt.
fs::path AwayFromGold(const fs::path& preds, double by, const std::string& name) {
  const blocks::learn::Split dev = blocks::learn::LoadSplit(blocks::testing::DataDir(), "dev");
  const fs::path out = Temp(name);
  std::ifstream in(preds);
  std::ofstream o(out);
  for (std::string line; std::getline(in, line);) {
    json j = json::parse(line);
    const auto& ex = dev.examples[j["index"].get<size_t>()];
    for (const auto& [k, gold] : {std::pair{"source", ex.source}, std::pair{"target", ex.target}}) {
      const Eigen::Vector3d p(j[k][0].get<double>(), j[k][1].get<double>(), j[k][2].get<double>());
      const Eigen::Vector3d moved = p + by * (p - gold).normalized();
      j[k] = {moved.x(), moved.y(), moved.z()};
    }
    o << j.dump() << "\n";
  }
  return out;
}

fs::path Score(const fs::path& preds, const std::string& name, const std::string& extra = "") {
  const fs::path out = Temp(name);
  const CliRun r = Blocks("score --split dev --predictions " + preds.string() + " --out " + out.string() + extra + DataFlag());
  EXPECT_EQ(r.code, 0) << r.output;
  return out / "score.json";
}

TEST(Gate, AWorseModelFailsTheSameOrJitteredPassesAndNoiseIsNeverStarred) {
  const fs::path d = Trained(3), base = d / "eval.json", preds = d / "p.jsonl", verdict = Temp("verdict.json");
  // The same file twice: pass, nothing starred.
  CliRun r = Blocks("compare " + base.string() + " " + base.string() + " --fail-if-worse --json " + verdict.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("target mean: +0.00 [+0.00, +0.00] numerical noise"), std::string::npos) << r.output;
  EXPECT_EQ(ReadJson(verdict)["gate"]["verdict"], "pass");
  // Predictions moved by 1e-9 m (away from the gold: every error grows by 7e-9 block lengths, an
  // interval wholly above 0): noise, whatever the margin (even 0), and never starred.
  const fs::path jittered = Score(AwayFromGold(preds, 1e-9, "jitter.jsonl"), "jitter");
  r = Blocks("compare " + base.string() + " " + jittered.string() + " --fail-if-worse --margin 0 --figures source-median,source-mean,"
             "target-median,target-mean");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(r.output.find(" *\n"), std::string::npos) << "noise starred:\n" << r.output;
  EXPECT_NE(r.output.find("excludes 0 (0 of 4)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("gate: pass"), std::string::npos) << r.output;
  r = Blocks("compare " + base.string() + " " + jittered.string());  // the star alone, without the gate
  EXPECT_EQ(r.output.find(" *\n"), std::string::npos) << "noise starred:\n" << r.output;
  // Predictions shifted by 1.5 block lengths: worse beyond doubt, exit 1, the verdict written.
  const fs::path shifted = Score(Shifted(preds, 1.5 * kBlock, "shift.jsonl"), "shift");
  r = Blocks("compare " + base.string() + " " + shifted.string() + " --fail-if-worse --json " + verdict.string());
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_TRUE(r.output.find("source mean: +") != std::string::npos && r.output.find("worse than the margin 0.10: FAIL") != std::string::npos)
      << r.output;
  const json v = ReadJson(verdict);
  EXPECT_EQ(v["gate"]["verdict"], "fail");
  EXPECT_EQ(v["gate"]["worse"], true);
  ASSERT_EQ(v["gate"]["figures"].size(), 2u) << "the default figures of files without physics: source-mean, target-mean";
  EXPECT_EQ(v["gate"]["figures"][0]["figure"], "source-mean");
  EXPECT_GT(v["gate"]["figures"][0]["ci95"][0].get<double>(), 0.10);
  EXPECT_EQ(v["gate"]["figures"][0]["verdict"], "fail");
  EXPECT_EQ(v["source"]["mean"]["significant"], true);
  // The other way round, the shifted model as BASE: the new one is better, pass.
  EXPECT_EQ(Blocks("compare " + shifted.string() + " " + base.string() + " --fail-if-worse").code, 0);
  // A margin wider than the shift's interval lets it pass.
  EXPECT_EQ(Blocks("compare " + base.string() + " " + shifted.string() + " --fail-if-worse --margin 5").code, 0);
  for (const auto& f : {verdict, jittered.parent_path(), shifted.parent_path()}) fs::remove_all(f);
}

TEST(Gate, AOneEpochModelFailsAgainstALongerTrainedOne) {
  const fs::path trained = Trained(3) / "eval.json", one = Trained(1) / "eval.json";
  const CliRun r = Blocks("compare " + trained.string() + " " + one.string() + " --fail-if-worse");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find(": FAIL"), std::string::npos) << r.output;
  EXPECT_EQ(Blocks("compare " + one.string() + " " + trained.string() + " --fail-if-worse").code, 0);
}

TEST(Gate, PlacementIsPairedPerInstructionFromTwoPhysicsRuns) {
  // Every 5th dev instruction (72 episodes) of a close model and of its predictions shifted by 1.5 block lengths.
  const fs::path near = NearGold("near.jsonl"), part = Shifted(near, 0, "part.jsonl", 5);
  const fs::path base = Score(part, "phys_base", " --physics --jobs 2 --allow-partial");
  const fs::path worse = Score(Shifted(near, 1.5 * kBlock, "part_shift.jsonl", 5), "phys_shift", " --physics --jobs 2 --allow-partial");
  const json s = ReadJson(base);
  const json& row = s["rows"][0];
  ASSERT_TRUE(row.contains("placement") && row.contains("success") && row.contains("right_block")) << row.dump();
  ASSERT_EQ(row["placement"]["errors"].size(), 72u);
  ASSERT_EQ(row["success"]["per_instruction"].size(), 72u);
  EXPECT_EQ(row["success"]["count"], s["physics"]["success"]["count"]);
  EXPECT_EQ(s["physics"]["right_block"]["count"], s["physics"]["grasped_gold_block"]);
  const double rate = s["physics"]["success"]["rate_percent"].get<double>();
  EXPECT_GT(rate, 50) << "the close model's moves mostly succeed";
  // The definition: the gold block grasped and at rest within 1 block length of the gold target.
  for (size_t i = 0; i < 72; ++i)
    EXPECT_EQ(row["success"]["per_instruction"][i].get<bool>(),
              row["right_block"]["per_instruction"][i].get<bool>() && row["placement"]["errors"][i].get<double>() <= 1.0) << i;
  EXPECT_LE(s["physics"]["success"]["ci95"][0].get<double>(), rate);
  EXPECT_LE(rate, s["physics"]["success"]["ci95"][1].get<double>());
  // The summary.json beside it is a file of rows too, with the same per-instruction placement.
  const json summary = ReadJson(base.parent_path() / "summary.json");
  EXPECT_EQ(summary["rows"][0]["placement"]["errors"], row["placement"]["errors"]);
  EXPECT_EQ(summary["clusters"], s["clusters"]);
  CliRun r = Blocks("compare " + base.string() + " " + worse.string() + " --fail-if-worse --figures placement-mean");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("placement mean: +"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(": FAIL"), std::string::npos) << r.output;
  // A folder names its score.json; the same run twice passes on every figure, success included.
  r = Blocks("compare " + base.parent_path().string() + " " + (base.parent_path() / "summary.json").string() +
             " --fail-if-worse --figures placement-mean,success");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("success %"), std::string::npos) << r.output;
  // A file without per-instruction placement, asked for a placement figure: refused naming both.
  const fs::path plain = Score(part, "plain", " --allow-partial");
  const fs::path out = Temp("no.json");
  r = Blocks("compare " + plain.string() + " " + base.string() + " --fail-if-worse --figures success --json " + out.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--figures success: " + plain.string() + " has no per-instruction placement"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
  // Success on its own: the shifted predictions grasp other blocks and put them down elsewhere.
  r = Blocks("compare " + base.string() + " " + worse.string() + " --fail-if-worse --figures success --success-margin 5");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("success: -"), std::string::npos) << r.output;
  for (const auto& f : {base.parent_path(), worse.parent_path(), plain.parent_path(), part, near}) fs::remove_all(f);
}

TEST(Gate, BadInputIsRefusedNamingItWithNothingWritten) {
  const fs::path d = Trained(1), base = d / "eval.json", out = Temp("bad.json"), test_json = Temp("test.json");
  const struct {
    std::string args, expected;
  } cases[] = {
      {" --fail-if-worse --margin nan", "'nan' is not a finite number"},
      {" --fail-if-worse --margin -0.5", "--margin -0.5: must lie in 0..10 block lengths"},
      {" --fail-if-worse --margin 1e9", "--margin 1e+09: must lie in 0..10 block lengths (a larger margin would pass any model)"},
      {" --fail-if-worse --success-margin 101", "--success-margin 101: must lie in 0..100"},
      {" --fail-if-worse --figures target-max", "--figures 'target-max': no such figure (the figures: source-median"},
      {" --fail-if-worse --figures ''", "--figures '': no such figure"},
      {" --fail-if-worse --figures placement-mean", "--figures placement-mean: " + base.string() + " has no per-instruction placement"},
      {" --margin 0.2", "--margin requires --fail-if-worse"},
  };
  for (const auto& c : cases) {
    const CliRun r = Blocks("compare " + base.string() + " " + base.string() + c.args + " --json " + out.string());
    EXPECT_EQ(r.code, 2) << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.expected), std::string::npos) << "expected \"" << c.expected << "\":\n" << r.output;
    EXPECT_FALSE(fs::exists(out)) << "written despite the error: " << c.args;
  }
  // Files of another split: refused naming both, exit 2, not a verdict.
  ASSERT_EQ(Blocks("eval --split test --models " + (d / "m").string() + " --json " + test_json.string() + DataFlag()).code, 0);
  const CliRun r = Blocks("compare " + base.string() + " " + test_json.string() + " --fail-if-worse --json " + out.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("are of different splits (dev, test)"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
  fs::remove_all(test_json);
}

}  // namespace test_gate
