// `blocks score` end to end: our own exported predictions reproduce `eval`'s figures exactly and,
// in physics, `simulate`'s; bad files are refused naming file:line with nothing written.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>

#include "cli_run.h"
#include "data_dir.h"
#include "fixture_dir.h"

namespace test_score {

namespace fs = std::filesystem;
using blocks::testing::Blocks;
using blocks::testing::CliRun;
using nlohmann::json;

std::string DataFlag() { return " --data " + blocks::testing::DataDir().string(); }
fs::path Temp(const std::string& name) { return blocks::testing::FreshTemp("blocks_score_", name); }

json ReadJson(const fs::path& p) {
  std::ifstream in(p);
  return json::parse(in);
}

// A one-epoch baseline pair and a one-epoch no-person pair (its source grasps the likeliest block,
// which the predictions file carries as "grasp"), trained once per test binary.
fs::path Models(const std::string& kind) {
  return blocks::testing::CachedFixture("score_" + kind, [&](const fs::path& d) {
    const CliRun r = Blocks("train " + kind + " --epochs 1 --out " + (d / "m").string() + DataFlag());
    ASSERT_EQ(r.code, 0) << r.output;
  }) / "m";
}

TEST(Score, OurOwnPredictionsReproduceEvalExactlyAndSimulateInPhysics) {
  for (const std::string kind : {"baseline", "auto"}) {
    const fs::path models = Models(kind), preds = Temp(kind + ".jsonl"), eval_json = Temp(kind + "_eval.json"),
                   out = Temp(kind + "_out"), sim = Temp(kind + "_sim");
    CliRun r = Blocks("eval --split dev --models " + models.string() + " --json " + eval_json.string() + " --predictions-out " +
                      preds.string() + DataFlag());
    ASSERT_EQ(r.code, 0) << r.output;
    r = Blocks("score --split dev --physics --jobs 2 --predictions " + preds.string() + " --out " + out.string() + DataFlag());
    ASSERT_EQ(r.code, 0) << r.output;
    // Output to a pipe is a log: whole progress lines, one per 5% (no carriage returns redrawing one line).
    EXPECT_EQ(r.output.find('\r'), std::string::npos);
    int progress_lines = 0;
    for (size_t p = r.output.find(" episodes ("); p != std::string::npos; p = r.output.find(" episodes (", p + 1)) ++progress_lines;
    EXPECT_EQ(progress_lines, 20) << r.output;
    EXPECT_NE(r.output.find("360/360 episodes (100%)"), std::string::npos) << r.output;
    const json e = ReadJson(eval_json)["rows"][0], s = ReadJson(out / "score.json");
    ASSERT_EQ(s["n"], 360);
    for (const char* q : {"source", "target"})
      for (const char* stat : {"median", "mean", "median_ci95", "mean_ci95", "errors"}) {
        ASSERT_TRUE(s["rows"][0][q].contains(stat)) << stat;
        EXPECT_EQ(s["rows"][0][q][stat], e[q][stat]) << kind << " " << q << " " << stat;
      }
    // compare pairs a score with the eval it came from: no difference at all.
    r = Blocks("compare " + eval_json.string() + " " + (out / "score.json").string());
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_NE(r.output.find("excludes 0 (0 of 4)"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("source mean"), std::string::npos) << r.output;
    // The same moves through simulate: every physical figure the same.
    r = Blocks("simulate --split dev --jobs 2 --models " + models.string() + " --out " + sim.string() + DataFlag());
    ASSERT_EQ(r.code, 0) << r.output;
    json a = ReadJson(sim / "summary.json"), b = s["physics"];
    for (const char* key : {"placement_error_vs_gold", "placement_error_vs_prediction", "model_error",
                            "max_other_displacement", "blocks_fallen", "grasped_gold_block", "targets_clamped", "episodes",
                            "success", "right_block"}) {
      ASSERT_TRUE(a.contains(key) && b.contains(key)) << key;
      EXPECT_EQ(a[key], b[key]) << kind << " " << key;
    }
    EXPECT_GT(b["grasped_gold_block"].get<int>(), 0);
    // Per instruction too: compare pairs the simulate folder with the score, no difference at all.
    EXPECT_EQ(a["rows"][0]["placement"]["errors"], s["rows"][0]["placement"]["errors"]);
    r = Blocks("compare " + (out / "score.json").string() + " " + sim.string() + " --fail-if-worse --figures placement-mean,success");
    EXPECT_EQ(r.code, 0) << r.output;
    EXPECT_NE(r.output.find("excludes 0 (0 of 7)"), std::string::npos) << r.output;
    for (const auto& d : {preds, eval_json, out, sim}) fs::remove_all(d);
  }
}

TEST(Score, BadFilesAreRefusedNamingTheLineAndWriteNothing) {
  const fs::path models = Models("baseline"), preds = Temp("p.jsonl"), out = Temp("bad_out");
  ASSERT_EQ(Blocks("eval --split dev --models " + models.string() + " --predictions-out " + preds.string() + DataFlag()).code, 0);
  std::vector<std::string> lines;
  {
    std::ifstream in(preds);
    for (std::string l; std::getline(in, l);) lines.push_back(l);
  }
  ASSERT_EQ(lines.size(), 360u);
  int files = 0;
  auto with = [&](size_t at, const std::string& line) {
    const fs::path f = Temp("case" + std::to_string(++files) + ".jsonl");
    std::ofstream o(f);
    for (size_t i = 0; i < lines.size(); ++i) o << (i == at ? line : lines[i]) << (i == at && line.empty() ? "" : "\n");
    return f;
  };
  const struct {
    fs::path file;
    std::string args, expected;
  } cases[] = {
      {with(7, "{\"split\": \"dev\", \"index\": 7, \"source\": [0, 0.07, 0], \"target\": [0.1, 0.07, null]}"),
       " --out " + out.string(), "case1.jsonl:8: \"target\"[2] is null"},
      {with(7, ""), " --physics --out " + out.string(), "1 of 360 dev instructions have no prediction (first: 7)"},
      {with(7, lines[8]), " --out " + out.string(), "case3.jsonl:9: index 8 is predicted twice (first on line 8)"},
      {preds, " --physics", "--physics needs --out DIR"},
      {Temp("missing.jsonl"), " --out " + out.string(), "cannot read the predictions file"},
      {preds, " --out /proc/nowhere", "/proc/nowhere: cannot create output directory"},
  };
  for (const auto& c : cases) {
    const CliRun r = Blocks("score --split dev --predictions " + c.file.string() + c.args + DataFlag());
    EXPECT_EQ(r.code, 2) << r.output;
    EXPECT_NE(r.output.find(c.expected), std::string::npos) << "expected \"" << c.expected << "\":\n" << r.output;
    EXPECT_FALSE(fs::exists(out)) << "written despite the error: " << c.expected;
  }
  // Predictions of dev are not scored as test.
  CliRun r = Blocks("score --split test --predictions " + preds.string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("a prediction for split \"dev\", not for test"), std::string::npos) << r.output;
  // A partial file when allowed: scored, with the missing ones said.
  r = Blocks("score --split dev --allow-partial --predictions " + with(7, "").string() + " --out " + out.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("1 instructions have no prediction (first: 7)"), std::string::npos) << r.output;
  EXPECT_EQ(ReadJson(out / "score.json")["n"], 359);
  EXPECT_EQ(ReadJson(out / "score.json")["partial"], true);
  // Points off the board are scored and named.
  r = Blocks("score --split dev --predictions " +
             with(5, "{\"split\": \"dev\", \"index\": 5, \"source\": [3.5, 0.07, 0], \"target\": [0, 0.07, 0]}").string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("1 predicted source point(s) lie off the board"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("instructions 5\n"), std::string::npos) << r.output;
  // Found by a hostile pass: a score without --physics into a physics run's folder dropped its physics.
  const fs::path phys = Temp("phys");
  r = Blocks("score --split dev --allow-partial --physics --predictions " + with(7, "").string() + " --out " + phys.string() +
             DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  r = Blocks("score --split dev --predictions " + preds.string() + " --out " + phys.string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("holds a run's episodes"), std::string::npos) << r.output;
  // Two partial scores of different instructions are not paired.
  const fs::path half_a = Temp("half_a"), half_b = Temp("half_b"), ha = Temp("ha.jsonl"), hb = Temp("hb.jsonl");
  {
    std::ofstream a(ha), b(hb);
    for (size_t i = 0; i < lines.size(); ++i) (i < 180 ? a : b) << lines[i] << "\n";
  }
  ASSERT_EQ(Blocks("score --split dev --allow-partial --predictions " + ha.string() + " --out " +
                   half_a.string() + DataFlag()).code, 0);
  ASSERT_EQ(Blocks("score --split dev --allow-partial --predictions " + hb.string() + " --out " +
                   half_b.string() + DataFlag()).code, 0);
  r = Blocks("compare " + (half_a / "score.json").string() + " " + (half_b / "score.json").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("score different instructions"), std::string::npos) << r.output;
  // One file named as two outputs is refused.
  const fs::path same = Temp("same");
  r = Blocks("eval --split dev --models " + models.string() + " --json " + same.string() + " --predictions-out " + same.string() +
             DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("--predictions-out and --json name one file"), std::string::npos) << r.output;
  // eval writes one pair's predictions.
  r = Blocks("eval --split dev --models " + models.string() + " " + models.string() + " --predictions-out " +
             Temp("two.jsonl").string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("give one --models directory (2 given)"), std::string::npos) << r.output;
  for (const auto& d : {preds, out}) fs::remove_all(d);
}

TEST(Score, ATestScoreIsRecordedInTheLedgerBesideThePredictions) {
  const fs::path models = Models("baseline"), dir = Temp("ledger_dir");
  fs::create_directories(dir);
  const fs::path preds = dir / "p.jsonl";
  ASSERT_EQ(Blocks("eval --split test --models " + models.string() + " --predictions-out " + preds.string() + DataFlag()).code, 0);
  CliRun r = Blocks("score --split test --predictions " + preds.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  ASSERT_EQ(Blocks("score --split test --predictions " + preds.string() + DataFlag()).code, 0);
  EXPECT_EQ(blocks::testing::CountLines(dir / "test_ledger.jsonl"), 2u);
  std::ifstream in(dir / "test_ledger.jsonl");
  std::string line;
  std::getline(in, line);
  const json j = json::parse(line);
  EXPECT_EQ(j["models"][0]["dir"], fs::absolute(preds).string());
  EXPECT_EQ(j["models"][0]["fingerprint"].get<std::string>().rfind("predictions_crc32=", 0), 0u) << line;
  ASSERT_EQ(Blocks("score --split dev --predictions " + preds.string() + " --allow-partial" + DataFlag()).code, 2);
  EXPECT_EQ(blocks::testing::CountLines(dir / "test_ledger.jsonl"), 2u) << "a refused run reads nothing";
  // A ledger that cannot be written: the score fails naming it before showing or writing a figure.
  fs::remove(dir / "test_ledger.jsonl");
  fs::create_directory(dir / "test_ledger.jsonl");
  const fs::path report = dir / "sc" / "score.json";
  r = Blocks("score --split test --predictions " + preds.string() + " --out " + (dir / "sc").string() + DataFlag());
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("cannot open the test ledger"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("p.jsonl  "), std::string::npos) << "a row shown without its ledger line:\n" << r.output;
  EXPECT_FALSE(fs::exists(report));
  fs::remove_all(dir);
}

TEST(Score, ImagesOfAPartialPhysicsRunAreBrowsableWithView) {
  const fs::path models = Models("baseline"), preds = Temp("v.jsonl"), part = Temp("v_part.jsonl"), out = Temp("view_out");
  ASSERT_EQ(Blocks("eval --split dev --models " + models.string() + " --predictions-out " + preds.string() + DataFlag()).code, 0);
  {
    std::ifstream in(preds);
    std::ofstream o(part);
    std::string l;
    for (int i = 0; std::getline(in, l); ++i)
      if (i % 60 == 0) o << l << "\n";
  }
  CliRun r = Blocks("score --split dev --allow-partial --physics --images --predictions " + part.string() + " --out " + out.string() +
                    DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(ReadJson(out / "score.json")["physics"]["episodes"], 6);
  for (const int i : {0, 60, 300}) EXPECT_TRUE(fs::exists(out / "images" / ("episode_" + std::to_string(i) + ".png"))) << i;
  r = Blocks("view " + out.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(out / "index.html"));
  std::ifstream page(out / "view" / "data.js");  // the viewer's rows
  const std::string data((std::istreambuf_iterator<char>(page)), std::istreambuf_iterator<char>());
  EXPECT_NE(data.find("\"images/episode_300.png\""), std::string::npos);
  EXPECT_NE(data.find("\"kind\":\"score\""), std::string::npos);
  for (const auto& d : {preds, part, out}) fs::remove_all(d);
}

TEST(Score, APhysicsRunResumesAfterItsLogIsCutAndRefusesAnotherRunsFolder) {
  const fs::path models = Models("baseline"), preds = Temp("r.jsonl"), out = Temp("resume_out");
  ASSERT_EQ(Blocks("eval --split dev --models " + models.string() + " --predictions-out " + preds.string() + DataFlag()).code, 0);
  const std::string score = "score --split dev --physics --jobs 2 --predictions " + preds.string() + " --out " + out.string() + DataFlag();
  ASSERT_EQ(Blocks(score).code, 0);
  const json whole = ReadJson(out / "score.json")["physics"];
  // Keep 100 whole lines and half of the next (a run killed mid-write), then resume.
  std::string text;
  {
    std::ifstream in(out / "episodes.jsonl");
    std::string l;
    for (int i = 0; i < 100 && std::getline(in, l); ++i) text += l + "\n";
    std::getline(in, l);
    text += l.substr(0, l.size() / 2);
  }
  std::ofstream(out / "episodes.jsonl", std::ios::trunc) << text;
  const CliRun r = Blocks(score);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("100 already done"), std::string::npos) << r.output;
  const json resumed = ReadJson(out / "score.json")["physics"];
  ASSERT_TRUE(whole.contains("placement_error_vs_gold"));
  EXPECT_EQ(resumed["placement_error_vs_gold"], whole["placement_error_vs_gold"]);
  EXPECT_EQ(resumed["episodes"], 360);
  // A duplicated line is not counted twice: the resume stops, naming it.
  {
    std::ifstream in(out / "episodes.jsonl");
    std::string first;
    std::getline(in, first);
    std::ofstream(out / "episodes.jsonl", std::ios::app) << first << "\n";
  }
  CliRun dup = Blocks(score);
  EXPECT_EQ(dup.code, 2);
  EXPECT_NE(dup.output.find("episodes.jsonl:361: episode"), std::string::npos) << dup.output;
  EXPECT_NE(dup.output.find("is in the log twice"), std::string::npos) << dup.output;
  // Another predictions file into the same folder is refused.
  const fs::path other = Temp("other.jsonl");
  {
    std::ifstream in(preds);
    std::ofstream o(other);
    std::string l;
    std::getline(in, l);
    o << l.substr(0, l.find("\"source\": [") + 11) << "0.5" << l.substr(l.find(',', l.find("\"source\": [")));
    o << "\n" << in.rdbuf();
  }
  dup = Blocks("score --split dev --physics --predictions " + other.string() + " --out " + out.string() + DataFlag());
  EXPECT_EQ(dup.code, 2);
  EXPECT_NE(dup.output.find("holds another run"), std::string::npos) << dup.output;
  for (const auto& d : {preds, out, other}) fs::remove_all(d);
}

}  // namespace test_score
