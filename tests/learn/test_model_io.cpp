// Model files: round trip and every kind of damage gives an error naming the file and problem.
#include <algorithm>
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "blocks/learn/model_io.h"
#include "blocks/learn/optim.h"
#include "temp_dir.h"

namespace blocks::learn {
namespace test_model_io {

namespace fs = std::filesystem;

class ModelFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = blocks::testing::FreshTemp("blocks_model_io_", ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    model_.vocabulary = Vocabulary::Build({{"move", "the", "block"}}, 1);
    model_.config.vocab = model_.vocabulary.size();
    model_.config.embed = 3;
    model_.config.hidden = 4;
    model_.predicts = Quantity::kTarget;
    model_.epoch = 7;
    Rng rng(3);
    model_.params.Init(model_.config, &rng);
    path_ = dir_ / "m.blkm";
    SaveBaselineModel(path_, model_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Bytes() {
    std::ifstream in(path_, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  void Put(const std::string& b) { std::ofstream(path_, std::ios::binary | std::ios::trunc) << b; }
  std::string LoadError() {
    try {
      LoadBaselineModel(path_);
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "";
  }
  fs::path dir_, path_;
  BaselineModel model_;
};

TEST_F(ModelFile, RoundTripsExactly) {
  const BaselineModel m = LoadBaselineModel(path_);
  EXPECT_EQ(m.predicts, Quantity::kTarget);
  EXPECT_EQ(m.epoch, 7);
  EXPECT_EQ(m.vocabulary.words(), model_.vocabulary.words());
  auto a = m.params;
  auto b = model_.params;
  const auto la = a.List(), lb = b.List();
  ASSERT_EQ(la.size(), lb.size());
  for (size_t i = 0; i < la.size(); ++i) EXPECT_EQ(*la[i].tensor, *lb[i].tensor) << la[i].name;
  for (const auto& e : fs::directory_iterator(dir_)) EXPECT_EQ(e.path().filename(), "m.blkm") << "stray temp file";
}

TEST_F(ModelFile, AutoModelsRoundTripUnderTheirOwnKind) {
  BaselineModel a = model_;
  a.config.board_features = 5;
  MakeAuto(&a.config, false);
  a.config.mixture_sigma = 0.75;
  a.config.readout_loss = 1.5;
  a.config.attention = true;
  a.config.direction_attention = true;
  Rng rng(4);
  a.params.Init(a.config, &rng);
  const fs::path path = dir_ / "auto.blkm";
  SaveBaselineModel(path, a);
  EXPECT_EQ(ReadTensorFile(path).kind, kAutoModelKind);
  EXPECT_EQ(ReadTensorFile(path_).kind, kBaselineModelKind) << "the regression models keep theirs";
  const BaselineModel m = LoadBaselineModel(path);
  EXPECT_EQ(m.config.objective, HeadObjective::kReferenceMixture);
  EXPECT_EQ(m.config.features, BlockFeatureSet::kRelational);
  EXPECT_EQ(m.config.mixture_sigma, 0.75);
  EXPECT_TRUE(m.config.offset);
  EXPECT_EQ(m.params.block_direction, a.params.block_direction);
  EXPECT_EQ(m.config.readout_loss, 1.5);
  EXPECT_TRUE(m.config.direction_attention);
  EXPECT_EQ(m.params.direction_attention, a.params.direction_attention);
  EXPECT_EQ(m.params.feature.w.cols(), kRelationalFeatureDim);
  EXPECT_EQ(ModelFingerprint(m), ModelFingerprint(a));
  // Every weight counts: one changed in the first tensor or in the last non-empty one changes the
  // fingerprint. (An empty tensor at the end, such as aux_query without the auxiliary loss, once
  // reset zlib's CRC to 0 for every model.)
  EXPECT_NE(ModelFingerprint(a), 0u);
  auto first = a.params.List().front();
  (*first.tensor)(0) += 1.0f;
  const uint32_t changed_first = ModelFingerprint(a);
  EXPECT_NE(changed_first, ModelFingerprint(m));
  auto list = a.params.List();
  auto last = std::find_if(list.rbegin(), list.rend(), [](const auto& t) { return t.tensor->size() > 0; });
  ASSERT_NE(last, list.rend());
  ASSERT_EQ(list.back().tensor->size(), 0) << "the case the comment above names: an empty last tensor";
  (*last->tensor)(last->tensor->size() - 1) += 1.0f;
  EXPECT_NE(ModelFingerprint(a), changed_first);
  // A file whose kind disagrees with its configuration (an edited header) is refused by name.
  TensorFile f = ReadTensorFile(path);
  f.kind = kBaselineModelKind;
  try {
    BaselineModelFromFile(f, path);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("auto.blkm"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("auto-model"), std::string::npos) << e.what();
  }
}

// The second hop over the blocks (BaselineConfig::relation): its three layers are in the files of
// models that use it and nowhere else (so every earlier model keeps its bytes and fingerprint), and
// a configuration that cannot hold it is refused by name.
TEST_F(ModelFile, ASecondHopOverTheBlocksIsWrittenOnlyWhereItIsUsed) {
  BaselineModel a = model_;
  a.config.board_features = 5;
  MakeAuto(&a.config, false);
  a.config.relation = 6;
  Rng rng(5);
  a.params.Init(a.config, &rng);
  const fs::path path = dir_ / "relation.blkm";
  SaveBaselineModel(path, a);
  const BaselineModel m = LoadBaselineModel(path);
  EXPECT_EQ(m.config.relation, 6);
  EXPECT_EQ(m.params.anchor.w, a.params.anchor.w);
  EXPECT_EQ(m.params.relation.w.rows(), 6);
  EXPECT_EQ(m.params.relation.w.cols(), kRelationInputs);
  EXPECT_EQ(m.params.relation_query.b, a.params.relation_query.b);
  const auto names = [](const TensorFile& f) {
    std::string all;
    for (const NamedTensor& t : f.tensors) all += t.name + " ";
    return all;
  };
  EXPECT_NE(names(ReadTensorFile(path)).find("relation_query.w"), std::string::npos) << names(ReadTensorFile(path));
  EXPECT_EQ(names(ReadTensorFile(path_)).find("relation"), std::string::npos) << names(ReadTensorFile(path_));
  EXPECT_EQ(names(ReadTensorFile(path_)).find("anchor"), std::string::npos) << names(ReadTensorFile(path_));
  // Edited headers: a negative width, and relation units without board features.
  for (const auto& [from, to, says] : {std::tuple<std::string, std::string, std::string>{"\"relation\":6", "\"relation\":-1", "relation = -1"},
                                       {"\"board_features\":5", "\"board_features\":0", "relation units without board features"}}) {
    TensorFile f = ReadTensorFile(path);
    const auto at = f.metadata.find(from);
    ASSERT_NE(at, std::string::npos) << f.metadata;
    f.metadata.replace(at, from.size(), to);
    try {
      BaselineModelFromFile(f, path);
      ADD_FAILURE() << "no error for " << to;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("relation.blkm"), std::string::npos) << e.what();
    }
  }
  BaselineConfig bad = a.config;
  bad.board_features = 0;
  BaselineParams<float> p;
  EXPECT_THROW(p.Init(bad, &rng), std::invalid_argument);
}

TEST_F(ModelFile, ACheckpointWrittenBeforeTheNewerEmptyTensorsResumes) {
  // A baseline checkpoint from before block_direction, attention and direction_attention existed
  // holds neither them nor their Adam moments; for a configuration where they are empty it must still resume.
  auto params = model_.params.List();
  AdamState adam;
  adam.Init(params);
  adam.step = 5;
  const fs::path ckpt = dir_ / "old.ckpt";
  WriteCheckpoint(ckpt, "baseline-checkpoint", "{\"a\":1}", {"[]", 0, 1.0}, model_.vocabulary.words(), params, adam);
  TensorFile f = ReadTensorFile(ckpt);
  const size_t before = f.tensors.size();
  std::erase_if(f.tensors, [](const NamedTensor& t) {
    return t.name.find("block_direction") != std::string::npos || t.name.find("attention") != std::string::npos;
  });
  ASSERT_EQ(f.tensors.size(), before - 9) << "the three empty tensors and their two moments each";
  WriteTensorFile(ckpt, f);
  AdamState back;
  back.Init(params);
  CheckpointProgress progress;
  ASSERT_TRUE(ReadCheckpoint(ckpt, "baseline-checkpoint", "{\"a\":1}", model_.vocabulary.words(), params, &back, &progress));
  EXPECT_EQ(back.step, 5);
  // A tensor that is not empty is still required.
  std::erase_if(f.tensors, [](const NamedTensor& t) { return t.name == "adam.v.offsets"; });
  WriteTensorFile(ckpt, f);
  EXPECT_THROW(ReadCheckpoint(ckpt, "baseline-checkpoint", "{\"a\":1}", model_.vocabulary.words(), params, &back, &progress),
               std::runtime_error);
}

TEST_F(ModelFile, TruncatedFileIsRejected) {
  const std::string b = Bytes();
  Put(b.substr(0, b.size() / 2));
  const std::string e = LoadError();
  EXPECT_NE(e.find(path_.string()), std::string::npos) << e;
  EXPECT_TRUE(e.find("checksum") != std::string::npos || e.find("truncated") != std::string::npos) << e;
  Put(b.substr(0, 10));
  EXPECT_NE(LoadError().find("truncated"), std::string::npos);
}

TEST_F(ModelFile, FlippedByteFailsTheChecksum) {
  std::string b = Bytes();
  b[b.size() / 2] ^= 0x40;
  Put(b);
  EXPECT_NE(LoadError().find("checksum mismatch"), std::string::npos);
}

TEST_F(ModelFile, WrongMagicAndVersionAreNamed) {
  std::string b = Bytes();
  b[0] = 'X';
  Put(b);
  EXPECT_NE(LoadError().find("bad magic"), std::string::npos);
  b = Bytes();
  b[0] = 'B';
  b[8] = 99;  // version field
  Put(b);
  EXPECT_NE(LoadError().find("format version 99"), std::string::npos);
}

TEST_F(ModelFile, ShapeMismatchIsNamed) {
  TensorFile f = ReadTensorFile(path_);
  for (auto& t : f.tensors)
    if (t.name == "lstm.wh") t.value = MatF::Zero(2, 2);
  WriteTensorFile(path_, f);
  const std::string e = LoadError();
  EXPECT_NE(e.find("'lstm.wh' is 2x2"), std::string::npos) << e;
}

TEST_F(ModelFile, MissingFileAndUnwritableDirectory) {
  EXPECT_NE(std::string([&] {
              try {
                LoadBaselineModel(dir_ / "absent.blkm");
              } catch (const std::runtime_error& e) {
                return std::string(e.what());
              }
              return std::string();
            }())
                .find("absent.blkm"),
            std::string::npos);
  EXPECT_THROW(SaveBaselineModel("/nonexistent/dir/m.blkm", model_), std::runtime_error);
}

}  // namespace test_model_io
}  // namespace blocks::learn
