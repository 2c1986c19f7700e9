// The region classifier: gradient check of the whole model, encoding, and a tiny training run.
#include <gtest/gtest.h>

#include "data_dir.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/region_classifier.h"
#include "gradcheck.h"
#include "temp_dir.h"

namespace blocks::learn {
namespace test_regions {

using testing::ExpectGradientsMatch;
using testing::RandomMat;

RegionClassifierConfig Tiny() {
  RegionClassifierConfig c;
  c.vocab = 7;
  c.embed = 4;
  c.hidden = 5;
  c.slots = 4;
  c.board = 3;
  return c;
}

class RegionGrad : public ::testing::TestWithParam<std::tuple<bool, bool>> {};

TEST_P(RegionGrad, WholeModelMatchesFiniteDifferences) {
  const bool random_upstream = std::get<0>(GetParam()), dropout = std::get<1>(GetParam());
  const RegionClassifierConfig c = Tiny();
  Rng rng(5);
  RegionClassifierParams<double> p, g;
  p.Init(c, &rng);
  p.lstm.wx *= 2.0;
  p.lstm.wh *= 2.0;
  g.Resize(c);
  RegionClassifierBatch<double> b;
  b.tokens = {{1, 2, 3}, {4, 5, 6, 0, 2}, {3}};
  b.world = RandomMat(3 * c.slots, 3, &rng, 0.8);
  b.label = {0, 3, 2};
  const MatD mask = SampleDropoutMask<double>(c.hidden, 3, 0.3, &rng);
  const MatD up = RandomMat(kNumQuadrants, 3, &rng);
  RegionClassifierCache<double> cache;
  RegionClassifierForward(c, p, b, dropout ? &mask : nullptr, &cache);
  RegionClassifierBackward(c, p, b, cache, &g, random_upstream ? &up : nullptr);
  ExpectGradientsMatch(p.List(), g.List(), [&] {
    RegionClassifierCache<double> cc;
    const double loss = RegionClassifierForward(c, p, b, dropout ? &mask : nullptr, &cc);
    return random_upstream ? (cc.probs.array() * up.array()).sum() : loss;
  });
}
INSTANTIATE_TEST_SUITE_P(UpstreamAndDropout, RegionGrad, ::testing::Combine(::testing::Bool(), ::testing::Bool()));

TEST(RegionClassifier, QuadrantIndicesAndEncoding) {
  for (int i = 0; i < kNumQuadrants; ++i) EXPECT_EQ(QuadrantIndex(QuadrantAt(i)), i);
  EXPECT_THROW(QuadrantIndex(RegionName::kLeft), std::invalid_argument);
  const Split dev = LoadSplit(blocks::testing::DataDir(), "dev");
  const Vocabulary v = Vocabulary::Build({Tokenize(dev.examples[0].instruction)}, 1);
  const auto b = MakeRegionBatch(v, {&dev.examples[0], &dev.examples[1]}, Quantity::kTarget, kMaxBlocks);
  EXPECT_EQ(b.world.rows(), 3 * kMaxBlocks);
  EXPECT_FLOAT_EQ(b.world(3, 0), static_cast<float>(dev.examples[0].world.xyz(0, 1))) << "block 1's x";
  EXPECT_EQ(b.label[0], QuadrantIndex(QuadrantOf(dev.examples[0].target)));
  const auto ranked = RankedQuadrants({0.1, 0.5, 0.3, 0.1});
  EXPECT_EQ(ranked[0].first, RegionName::kUpperRight);
  EXPECT_EQ(ranked[1].first, RegionName::kLowerLeft);
}

TEST(RegionClassifier, TinyRunLearnsAndTheFileRoundTrips) {
  const Split train = LoadSplit(blocks::testing::DataDir(), "train");
  RegionTrainConfig c;
  c.epochs = 4;
  c.model.embed = 16;
  c.model.hidden = 16;
  c.max_train_moves = 10;
  c.adam.learning_rate = 0.01;
  RegionClassifierModel m;
  const auto losses = TrainRegionClassifierInMemory(c, Quantity::kTarget, train, &m);
  ASSERT_EQ(losses.size(), 4u);
  EXPECT_LT(losses.back(), losses.front()) << "the training loss falls";
  EXPECT_EQ(losses, TrainRegionClassifierInMemory(c, Quantity::kTarget, train, nullptr)) << "same seed, same losses";
  const auto path = blocks::testing::FreshTemp("blocks_regions_", "roundtrip.blkm");
  SaveRegionClassifier(path, m);
  const RegionClassifierModel back = LoadRegionClassifier(path);
  std::vector<const Example*> exs = {&train.examples[0], &train.examples[100]};
  EXPECT_EQ(QuadrantProbabilities(back, exs), QuadrantProbabilities(m, exs));
  double sum = 0;
  const auto probs = QuadrantProbabilities(m, exs);
  for (double p : probs[0]) sum += p;
  EXPECT_NEAR(sum, 1.0, 1e-6);
  std::filesystem::remove(path);
}

}  // namespace test_regions
}  // namespace blocks::learn
