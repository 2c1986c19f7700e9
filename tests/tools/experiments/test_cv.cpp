// `blocks cv`: folds dealt by task (no task on both sides of a fold), the pooled split's
// re-indexing, and a smoke run end to end (resumed as cached with identical files; a folder dealt
// otherwise refused).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <set>

#include "cli_run.h"
#include "data_dir.h"
#include "fixture_dir.h"
#include "blocks/learn/data.h"

namespace test_cv {

namespace fs = std::filesystem;
using blocks::testing::Blocks;
using blocks::testing::CliRun;
using nlohmann::json;

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

TEST(Cv, FoldsAreDealtByTaskAndEveryTaskIsHeldOutOnce) {
  const auto folds = blocks::learn::DealFolds(40, 5);
  ASSERT_EQ(folds.size(), 5u);
  std::multiset<int> held;
  for (const auto& f : folds) {
    std::set<int> out, in;
    for (const auto& t : f.held_out) out.insert(t.task);
    for (const auto* side : {&f.dev, &f.train})
      for (const auto& t : *side) EXPECT_TRUE(in.insert(t.task).second) << "a task both in dev and train";
    for (int t : out) EXPECT_EQ(in.count(t), 0u) << "task " << t << " held out and trained on";
    EXPECT_EQ(out.size() + in.size(), 40u);
    EXPECT_EQ(f.held_out.size(), 8u);
    EXPECT_EQ(f.dev.size(), 4u);  // the standard split's proportion: 4 dev tasks to 28 train tasks
    held.insert(out.begin(), out.end());
  }
  for (int t = 0; t < 40; ++t) EXPECT_EQ(held.count(t), 1u) << t;
  EXPECT_THROW(blocks::learn::DealFolds(40, 1), std::invalid_argument);
  EXPECT_THROW(blocks::learn::DealFolds(3, 5), std::invalid_argument);
}

TEST(Cv, SplitOfTasksReindexesWholeTasks) {
  const fs::path dir = blocks::testing::DataDir();
  const blocks::learn::Split dev = blocks::learn::LoadSplit(dir, "dev"), test = blocks::learn::LoadSplit(dir, "test");
  const blocks::learn::Split s = blocks::learn::SplitOfTasks({&dev, &test}, {{1, 7}, {0, 0}}, "two");
  ASSERT_EQ(s.tasks.size(), 2u);
  EXPECT_EQ(s.tasks[0].name, test.tasks[7].name);
  EXPECT_EQ(s.tasks[1].name, dev.tasks[0].name);
  size_t n = 0;
  for (const auto& t : {test.tasks[7], dev.tasks[0]})
    for (const auto& m : t.moves) n += static_cast<size_t>(m.end - m.begin);
  ASSERT_EQ(s.examples.size(), n);
  // Each move's range points at its own instructions in the new split.
  const auto& m = s.tasks[1].moves[0];
  const auto& orig = dev.tasks[0].moves[0];
  EXPECT_EQ(s.examples[static_cast<size_t>(m.begin)].instruction, dev.examples[static_cast<size_t>(orig.begin)].instruction);
  int covered = 0;
  for (const auto& [b, e] : s.moves) {
    EXPECT_EQ(b, covered);
    covered = e;
  }
  EXPECT_EQ(covered, static_cast<int>(s.examples.size()));
  // The checksum names the tasks and their order.
  EXPECT_NE(s.checksum, blocks::learn::SplitOfTasks({&dev, &test}, {{0, 0}, {1, 7}}, "two").checksum);
  EXPECT_THROW(blocks::learn::SplitOfTasks({&dev, &test}, {{0, 0}, {0, 0}}, "twice"), std::invalid_argument);
  EXPECT_THROW(blocks::learn::SplitOfTasks({&dev, &test}, {{2, 0}}, "no part"), std::invalid_argument);
  EXPECT_THROW(blocks::learn::SplitOfTasks({&dev, &test}, {{0, 99}}, "no task"), std::invalid_argument);
}

TEST(Cv, SmokeRunPoolsEveryInstructionResumesAsCachedAndRefusesAnotherDeal) {
  const fs::path out = blocks::testing::FreshTemp("blocks_cv_", "run");
  const std::string args = "cv --folds 2 --rows M2 --epochs 1 --out " + out.string() + " --data " + blocks::testing::DataDir().string();
  CliRun r = Blocks(args);
  ASSERT_EQ(r.code, 0) << r.output;
  const json cv = json::parse(Slurp(out / "cv.json"));
  EXPECT_EQ(cv["n"], 3573);  // every instruction of train, dev and test, once, out of fold
  EXPECT_EQ(cv["tasks"], 40);
  EXPECT_EQ(cv["test_instructions"], 720);
  ASSERT_EQ(cv["rows"].size(), 1u);
  const json& row = cv["rows"][0];
  for (const char* q : {"source", "target"}) {
    const double mean = row["ours"][q]["mean"];
    EXPECT_GT(mean, 0.5);
    EXPECT_LT(mean, 10.0);
    EXPECT_LE(row["ours"][q]["mean_ci95"][0].get<double>(), mean);
    EXPECT_GE(row["ours"][q]["mean_ci95"][1].get<double>(), mean);
  }
  ASSERT_EQ(row["folds"].size(), 2u);
  EXPECT_EQ(row["folds"][0]["instructions"].get<int>() + row["folds"][1]["instructions"].get<int>(), 3573);
  EXPECT_TRUE(fs::exists(out / "models" / "test_ledger.jsonl"));
  const std::string first = Slurp(out / "cv.json");
  // Again: every step cached, the same file byte for byte, and one more test read on record.
  r = Blocks(args);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("cached"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("training (") , std::string::npos) << r.output;
  EXPECT_NE(r.output.find("read 1 time before"), std::string::npos) << r.output;
  EXPECT_EQ(Slurp(out / "cv.json"), first);
  // The same run as a plan (every fold's pair a step) run two at a time by the GNU parallel driver,
  // then assembled: the very same file.
  const fs::path spread = blocks::testing::FreshTemp("blocks_cv_", "spread");
  const std::string spread_args = "cv --folds 2 --rows M2 --epochs 1 --out " + spread.string() + " --data " +
                                  blocks::testing::DataDir().string();
  r = Blocks(spread_args + " --plan");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("2 steps (0 done)"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(spread / "cv.json"));
  r = Blocks(spread_args + " --step no-such-step");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("folds2-fold1-m2-seed1 folds2-fold2-m2-seed1"), std::string::npos) << r.output;
  r = Blocks(spread_args + " --no-train");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("not trained yet"), std::string::npos) << r.output;
  r = blocks::testing::RunShell("bash " + std::string(BLOCKS_SOURCE_DIR) + "/tools/drivers/parallel/run_plan.sh " + (spread / "plan").string() +
                                " --jobs 2");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(Slurp(spread / "cv.json"), first);
  // A model of a finished step cut after training: the step is refused by the file's name, not
  // "cached" (which would leave the error to the assembling, at every rerun).
  const fs::path cut = spread / "models" / "folds2-fold1-m2-seed1" / "source.blkm";
  fs::resize_file(cut, fs::file_size(cut) / 2);
  r = Blocks(spread_args + " --step folds2-fold1-m2-seed1");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(cut.string() + ": "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("move that folder away to retrain it"), std::string::npos) << r.output;
  EXPECT_EQ(Slurp(spread / "cv.json"), first);
  r = Blocks(spread_args + " --step ''");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--step: an empty name"), std::string::npos) << r.output;
  // A fold record that does not match this deal (other data, another rule) is refused by name.
  const fs::path record = out / "models" / "folds2-fold1.json";
  json f = json::parse(Slurp(record));
  f["held_out"][0] = "another task";
  std::ofstream(record) << f.dump(2) << "\n";
  r = Blocks(args);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("folds2-fold1.json"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("dealt from other data"), std::string::npos) << r.output;
}

// --ensemble: each fold's auto seeds also as one model, the row "auto x2" beside "auto", paired
// against it; its out-of-fold errors are the ensemble's, not a seed's; refused without seeds to pool.
TEST(Cv, TheEnsembleRowPoolsEachFoldsSeeds) {
  const fs::path out = blocks::testing::FreshTemp("blocks_cv_", "ensemble");
  const std::string base = "cv --folds 2 --rows auto --epochs 1 --out " + out.string() + " --data " + blocks::testing::DataDir().string();
  CliRun r = Blocks(base + " --seeds 1 --ensemble");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("--ensemble pools a row's seeds: give --seeds 2 or more (1 given)"), std::string::npos) << r.output;
  r = Blocks("cv --folds 2 --rows M2 --seeds 2 --ensemble --epochs 1 --out " + out.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("--rows has no auto"), std::string::npos) << r.output;
  r = Blocks(base + " --seeds 2 --ensemble");
  ASSERT_EQ(r.code, 0) << r.output;
  const json cv = json::parse(Slurp(out / "cv.json"));
  ASSERT_EQ(cv["rows"].size(), 2u);
  const json &single = cv["rows"][0], &ens = cv["rows"][1];
  EXPECT_EQ(single["row"], "auto");
  EXPECT_EQ(single["seeds"], 2);
  EXPECT_EQ(ens["row"], "auto x2");
  EXPECT_EQ(ens["seeds"], 1);
  EXPECT_EQ(ens["ensemble_of_seeds"], 2);
  EXPECT_EQ(ens["difference"]["against"], "auto");
  for (const char* q : {"source", "target"}) {
    const double e = ens["ours"][q]["mean"], s1 = single["ours"][q]["per_seed"][0]["mean"], s2 = single["ours"][q]["per_seed"][1]["mean"];
    EXPECT_NE(e, s1) << q;
    EXPECT_NE(e, s2) << q;
    EXPECT_GT(e, 0.3) << q;
    EXPECT_LT(e, 10.0) << q;
  }
  EXPECT_NE(r.output.find("auto x2"), std::string::npos) << r.output;
  EXPECT_NE(Slurp(out / "cv.md").find("| auto x2 | auto |"), std::string::npos) << Slurp(out / "cv.md");
  fs::remove_all(out);
}

}  // namespace test_cv
