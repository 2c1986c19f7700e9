// A fixed-seed tiny training run against committed losses, resume == uninterrupted, and thread
// count independence.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>

#include "data_dir.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/train.h"
#include "temp_dir.h"

namespace blocks::learn {
namespace test_train_golden {

namespace fs = std::filesystem;

using blocks::testing::DataDir;

TrainConfig TinyConfig() {
  TrainConfig c;
  c.epochs = 3;
  c.seed = 42;
  c.model.embed = 16;
  c.model.hidden = 16;
  c.max_train_moves = 6;
  return c;
}

TEST(TrainGolden, TinyRunMatchesCommittedLosses) {
  const Split train = LoadSplit(DataDir(), "train");
  const auto a = TrainBaselineInMemory(TinyConfig(), Quantity::kSource, train, nullptr);
  const auto b = TrainBaselineInMemory(TinyConfig(), Quantity::kSource, train, nullptr);
  ASSERT_EQ(a.size(), 3u);
  EXPECT_EQ(a, b) << "same seed, same thread count must give identical losses";
  // Committed from the first run of this build (m^2). A change to the data pipeline,
  // initialisation, dropout stream, layers or optimiser moves these.
  const std::vector<double> golden = {0.58857473979393637, 0.57723999271790183, 0.57514294981956482};
  ASSERT_EQ(golden.size(), a.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], golden[i], 1e-5 * golden[i]) << "epoch " << i + 1;
  EXPECT_LT(a.back(), a.front()) << "tiny run should reduce its training loss";
}

nlohmann::json History(const fs::path& dir, const char* which) {
  std::ifstream in(dir / "train_log.json");
  return nlohmann::json::parse(in)[which]["history"];
}

std::string HistoryOf(const fs::path& dir, const char* which) {
  auto h = History(dir, which);
  for (auto& r : h) r.erase("seconds");
  return h.dump();
}

std::vector<double> Column(const fs::path& dir, const char* which, const char* field) {
  std::vector<double> out;
  for (const auto& r : History(dir, which)) out.push_back(r[field].get<double>());
  return out;
}

// The first 18 dev instructions: enough to choose epochs by, quick to evaluate.
Split TinyDev() {
  Split dev = LoadSplit(DataDir(), "dev");
  dev.examples.resize(18);
  return dev;
}

// `c` trained into `dir` as a run stopped after its first epoch and resumed to the end.
void TrainInterruptedAndResumed(TrainConfig c, const Split& train, const Split& dev, const fs::path& dir) {
  const int epochs = c.epochs;
  c.epochs = 1;
  TrainBaseline(c, train, dev, dir, nullptr);
  c.epochs = epochs;
  TrainBaseline(c, train, dev, dir, nullptr);
}

TEST(TrainGolden, ResumedRunEqualsUninterruptedAndThreadsDoNotMatter) {
  const Split train = LoadSplit(DataDir(), "train");
  const Split dev = TinyDev();
  const fs::path base = blocks::testing::FreshTemp("blocks_train_", "resume");
  fs::remove_all(base);
  TrainConfig c = TinyConfig();
  c.threads = 1;
  TrainBaseline(c, train, dev, base / "full", nullptr);
  c.threads = 2;
  TrainBaseline(c, train, dev, base / "full2", nullptr);
  TrainInterruptedAndResumed(c, train, dev, base / "resumed");
  for (const char* which : {"source", "target"}) {
    EXPECT_EQ(HistoryOf(base / "full", which), HistoryOf(base / "resumed", which)) << which;
    EXPECT_EQ(HistoryOf(base / "full", which), HistoryOf(base / "full2", which)) << which;
  }
  // A checkpoint of another configuration is refused, not silently mixed in.
  c.seed = 43;
  EXPECT_THROW(TrainBaseline(c, train, dev, base / "full", nullptr), std::runtime_error);
  fs::remove_all(base);
}

TEST(TrainGolden, TheWeightAverageIsWhatDevScoresItResumesExactlyAndLeavesTrainingAlone) {
  const Split train = LoadSplit(DataDir(), "train");
  const Split dev = TinyDev();
  const fs::path base = blocks::testing::FreshTemp("blocks_train_average_", "dir");
  fs::remove_all(base);
  TrainConfig c = TinyConfig();
  c.threads = 1;
  TrainBaseline(c, train, dev, base / "plain", nullptr);
  c.weight_average = 0.9;
  TrainBaseline(c, train, dev, base / "full", nullptr);
  TrainInterruptedAndResumed(c, train, dev, base / "resumed");
  for (const char* which : {"source", "target"}) {
    // The average is kept beside the optimisation, which it does not touch...
    EXPECT_EQ(Column(base / "plain", which, "train_loss"), Column(base / "full", which, "train_loss")) << which;
    // ...and it is what dev scores.
    const auto plain = Column(base / "plain", which, "dev_mean");
    const auto averaged = Column(base / "full", which, "dev_mean");
    for (size_t e = 0; e < plain.size(); ++e) EXPECT_NE(plain[e], averaged[e]) << which << " epoch " << e + 1;
    // The checkpoint holds the average: a resumed run scores what the uninterrupted one did.
    EXPECT_EQ(HistoryOf(base / "full", which), HistoryOf(base / "resumed", which)) << which;
  }
  // A run without the average does not resume an averaged one's checkpoint.
  c.weight_average = 0.0;
  EXPECT_THROW(TrainBaseline(c, train, dev, base / "full", nullptr), std::runtime_error);
  fs::remove_all(base);
}

TEST(TrainGolden, AFinishedRunIsRecognisedOnlyForItsOwnConfiguration) {
  const Split train = LoadSplit(DataDir(), "train");
  const Split dev = TinyDev();
  const fs::path dir = blocks::testing::FreshTemp("blocks_finished_run_", "dir");
  fs::remove_all(dir);
  TrainConfig c = TinyConfig();
  c.epochs = 2;
  EXPECT_FALSE(FinishedRun(c, train, dir)) << "nothing there";
  TrainBaseline(c, train, dev, dir, nullptr);
  EXPECT_TRUE(FinishedRun(c, train, dir));
  TrainConfig more = c;
  more.epochs = 3;
  EXPECT_FALSE(FinishedRun(more, train, dir)) << "an epoch remains: resume, do not reuse";
  {
    // A recipe of fewer epochs may reuse the run only if both dev-best epochs are within them.
    std::ifstream in(dir / "train_log.json");
    const nlohmann::json log = nlohmann::json::parse(in);
    const int best = std::max(log.at("source").at("best_epoch").get<int>(), log.at("target").at("best_epoch").get<int>());
    ASSERT_EQ(best, 2) << "the tiny run's dev-best epoch moved; this check needs one past epoch 1";
    TrainConfig fewer = c;
    fewer.epochs = 1;
    try {
      FinishedRun(fewer, train, dir);
      ADD_FAILURE() << "a run whose dev-best epoch 2 is past the recipe's 1 epoch was taken as finished";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("dev-best epoch 2, past this recipe's 1 epochs"), std::string::npos) << e.what();
    }
  }
  TrainConfig other = c;
  other.model.dropout = 0.3;  // the same files, another recipe
  EXPECT_THROW(FinishedRun(other, train, dir), std::runtime_error);
  other = c;
  other.shuffle = true;
  EXPECT_THROW(FinishedRun(other, train, dir), std::runtime_error);
  fs::remove(dir / "target.ckpt");
  EXPECT_FALSE(FinishedRun(c, train, dir)) << "a checkpoint is missing";
  fs::remove_all(dir);
}

// From a folder's files alone, whether its training finished, and if not which
// model has how many epochs of how many (every command that loads models asks this).
TEST(TrainGolden, AnUnfinishedTrainingIsToldFromTheFolderAlone) {
  const Split train = LoadSplit(DataDir(), "train");
  const Split dev = TinyDev();
  const fs::path dir = blocks::testing::FreshTemp("blocks_unfinished_", "dir");
  fs::remove_all(dir);
  TrainConfig c = TinyConfig();
  c.epochs = 2;
  TrainBaseline(c, train, dev, dir, nullptr);
  EXPECT_EQ(UnfinishedTraining(dir), "");
  const fs::path log = dir / "train_log.json", kept = dir / "kept_log.json";
  fs::copy_file(log, kept);
  // Killed before the log: both checkpoints there, no log.
  fs::remove(log);
  EXPECT_EQ(UnfinishedTraining(dir), dir.string() + ": the training of its models did not finish (source model: 2 of 2 epochs "
                                                    "done; target model: 2 of 2 epochs done; no train_log.json)");
  EXPECT_FALSE(FinishedRun(c, train, dir)) << "the same check: demo and table resume it";
  // A later run for more epochs, killed after its third (its files then are these, beside the
  // first run's log).
  c.epochs = 3;
  TrainBaseline(c, train, dev, dir, nullptr);
  EXPECT_EQ(UnfinishedTraining(dir), "");
  fs::copy_file(kept, log, fs::copy_options::overwrite_existing);
  const std::string later = UnfinishedTraining(dir);
  EXPECT_NE(later.find("source model: 3 of 3 epochs done; target model: 3 of 3 epochs done; train_log.json is of an earlier run of 2 "
                       "epochs"),
            std::string::npos)
      << later;
  EXPECT_FALSE(FinishedRun(c, train, dir));
  // Models copied without their checkpoints but with the log: finished; without either: unknown.
  TrainBaseline(c, train, dev, dir, nullptr);
  fs::remove(dir / "source.ckpt");
  fs::remove(dir / "target.ckpt");
  EXPECT_EQ(UnfinishedTraining(dir), "");
  fs::remove(log);
  EXPECT_NE(UnfinishedTraining(dir).find("source model: no checkpoint; target model: no checkpoint; no train_log.json"),
            std::string::npos);
  // A log whose JSON gives a key twice is named with its line.
  std::ofstream(log) << "{\"epochs\": 3,\n \"epochs\": 4}\n";
  try {
    UnfinishedTraining(dir);
    ADD_FAILURE() << "a log with a key given twice was read";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(log.string() + ":2: the key \"epochs\" is given twice in one object (first at line 1)"),
              std::string::npos)
        << e.what();
  }
  fs::remove_all(dir);
}

TEST(TrainGolden, ATargetReadingTheMovedBlockIsTiedToItsSourceModel) {
  const Split train = LoadSplit(DataDir(), "train");
  const Split dev = TinyDev();
  const fs::path dir = blocks::testing::FreshTemp("blocks_source_feature_", "dir");
  fs::remove_all(dir);
  TrainConfig c = TinyConfig();
  c.epochs = 1;
  c.auto_model = true;
  c.auto_features = BlockFeatureSet::kRelational;
  c.model.board_features = 8;
  c.target_source_feature = true;
  TrainBaseline(c, train, dev, dir, nullptr);
  EXPECT_TRUE(FinishedRun(c, train, dir));
  // Another source model in the folder (retrained, copied in): the target, selected on dev with
  // the first one's predictions, is not reused or resumed.
  TensorFile source = ReadTensorFile(dir / "source.blkm");
  source.tensors.front().value(0, 0) += 0.5f;
  WriteTensorFile(dir / "source.blkm", source);
  try {
    FinishedRun(c, train, dir);
    ADD_FAILURE() << "a target tied to another source model was taken as finished";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("source_fingerprint"), std::string::npos) << e.what();
  }
  EXPECT_THROW(TrainBaseline(c, train, dev, dir, nullptr), std::runtime_error);
  fs::remove_all(dir);
}

}  // namespace test_train_golden
}  // namespace blocks::learn
