// The whole Bisk baseline model: gradient check and forward-pass properties.
#include <gtest/gtest.h>

#include <filesystem>

#include "blocks/learn/baseline.h"
#include "blocks/learn/data.h"
#include "blocks/learn/model_io.h"
#include "gradcheck.h"
#include "temp_dir.h"

namespace blocks::learn {
namespace test_baseline {

using testing::ExpectGradientsMatch;
using testing::RandomMat;

BaselineConfig TinyConfig() {
  BaselineConfig c;
  c.vocab = 7;
  c.embed = 4;
  c.hidden = 5;
  c.slots = 6;
  c.directions = 3;
  return c;
}

BaselineBatch<double> TinyBatch(const BaselineConfig& c, Rng* rng) {
  BaselineBatch<double> b;
  b.tokens = {{1, 2, 3, 4}, {5, 6}, {0, 2, 2, 1, 3}};  // unequal lengths: right padding is exercised
  const int nb = b.size();
  b.world = RandomMat(3, c.slots * nb, rng, 0.8);
  b.slot_mask = MatD::Ones(c.slots, nb);
  b.slot_mask.bottomRows(2).setZero();  // two padded slots per example
  b.gold = RandomMat(3, nb, rng, 0.8);
  b.features = RandomMat(c.FeatureDim(), c.slots * nb, rng);
  return b;
}

// (random upstream gradient instead of the loss, board-aware variant, advice model)
class BaselineGrad : public ::testing::TestWithParam<std::tuple<bool, bool, bool>> {};

TEST_P(BaselineGrad, WholeModelMatchesFiniteDifferences) {
  const bool random_upstream = std::get<0>(GetParam());
  BaselineConfig c = TinyConfig();
  if (std::get<1>(GetParam())) c.board_features = 4;
  if (std::get<2>(GetParam())) c.advice_dim = 3;
  Rng rng(11);
  BaselineParams<double> p, g;
  p.Init(c, &rng);
  p.lstm.wx *= 2.0;
  p.lstm.wh *= 2.0;
  g.Resize(c);
  auto batch = TinyBatch(c, &rng);
  if (c.advice_dim > 0) {
    batch.advice = RandomMat(c.advice_dim, batch.size(), &rng);
    batch.has_advice = {1, 0, 1};  // one example without advice
  }
  const MatD mask = SampleDropoutMask<double>(c.hidden, batch.size(), 0.3, &rng);
  const MatD up = RandomMat(3, batch.size(), &rng);
  BaselineCache<double> cache;
  BaselineForward(c, p, batch, &mask, &cache);
  BaselineBackward(c, p, batch, cache, &g, random_upstream ? &up : nullptr);
  ExpectGradientsMatch(p.List(), g.List(), [&] {
    BaselineCache<double> cc;
    const double loss = BaselineForward(c, p, batch, &mask, &cc);
    return random_upstream ? (cc.prediction.array() * up.array()).sum() : loss;
  });
}
INSTANTIATE_TEST_SUITE_P(LossAndRandomUpstream, BaselineGrad,
                         ::testing::Combine(::testing::Bool(), ::testing::Bool(), ::testing::Bool()));

// The faithful model as Bisk's code has it: padded slots in an unmasked softmax, the 1/2 quadloss.
TEST(BaselineGradBiskPadding, WholeModelMatchesFiniteDifferences) {
  BaselineConfig c = TinyConfig();
  MakeBiskFaithful(&c);
  Rng rng(21);
  BaselineParams<double> p, g;
  p.Init(c, &rng);
  p.lstm.wx *= 2.0;
  g.Resize(c);
  auto batch = TinyBatch(c, &rng);
  batch.world.setConstant(kBiskPaddingCoordinate);  // then the real blocks over it
  batch.world.leftCols(4) = RandomMat(3, 4, &rng, 0.8);
  batch.slot_mask.setOnes();
  const MatD mask = SampleDropoutMask<double>(c.hidden, batch.size(), 0.3, &rng);
  BaselineCache<double> cache;
  const double loss = BaselineForward(c, p, batch, &mask, &cache);
  EXPECT_NEAR(loss, 0.5 * (cache.prediction - batch.gold).colwise().squaredNorm().sum() / batch.size(), 1e-12);
  BaselineBackward(c, p, batch, cache, &g);
  ExpectGradientsMatch(p.List(), g.List(), [&] {
    BaselineCache<double> cc;
    return BaselineForward(c, p, batch, &mask, &cc);
  });
}

// The no-person model's reference mixture (random upstream gradient instead of the loss; the head:
// 0 the source, no offset; 1 the target with per-block offsets; 2 a shared offset, no board features).
// 3 the target read out by the mixture's mean; 4 the target with word attention; 5, 6 the target and
// the source with the readout loss on the mean readout; 7, 8 the direction head's own attention;
// 9 the target reading the moved block (one more block feature); 10 with landmarks too; 11 the
// target with the auxiliary loss of choosing the moved block (source_aux); 12, 13 the target and the
// source with a second hop over the blocks (relation).
class AutoGrad : public ::testing::TestWithParam<std::tuple<bool, int>> {};

TEST_P(AutoGrad, ReferenceMixtureMatchesFiniteDifferences) {
  const bool random_upstream = std::get<0>(GetParam());
  const int head = std::get<1>(GetParam());
  BaselineConfig c = TinyConfig();
  c.board_features = 4;
  MakeAuto(&c, head == 0);
  c.mixture_sigma = 2.0;  // soft responsibilities at the tiny boards' distances
  if (head == 2) c.board_features = 0;
  if (head == 3) c.readout = MixtureReadout::kMean;
  if (head == 4) c.attention = true;
  if (head >= 5) {  // the readout loss on the mean readout: 5 the target, 6 the source
    MakeAuto(&c, head == 6);
    c.mixture_sigma = 2.0;
    c.readout = MixtureReadout::kMean;
    c.readout_loss = 0.7;
  }
  if (head >= 7) {  // the direction head's own attention: 7 with word attention, the mean and the readout loss; 8 alone
    c.direction_attention = true;
    c.attention = head == 7;
    if (head == 8) {
      c.readout = MixtureReadout::kMode;
      c.readout_loss = 0.0;
    }
  }
  if (head >= 9) {
    c.source_feature = head <= 10;
    c.landmarks = head == 10;
    c.source_aux = head == 11 ? 0.8 : 0.0;
    c.readout = MixtureReadout::kMean;
    c.readout_loss = 0.7;
  }
  if (head >= 12) {
    MakeAuto(&c, head == 13);
    c.mixture_sigma = 2.0;
    c.direction_attention = false;  // (the blocks above leave no source feature and no auxiliary loss for 12, 13)
    c.attention = true;
    c.relation = 3;
  }
  Rng rng(31 + head);
  BaselineParams<double> p, g;
  p.Init(c, &rng);
  p.lstm.wx *= 2.0;
  if (c.PerBlockOffset()) p.block_direction *= 3.0;
  if (c.direction_attention) p.direction_attention *= 3.0;  // weights far from uniform
  if (c.relation > 0) {
    p.anchor.w *= 3.0;
    p.relation_query.w *= 3.0;
  }
  g.Resize(c);
  auto batch = TinyBatch(c, &rng);
  batch.gold.col(0) = batch.world.col(1);  // one gold exactly on a block, as every source is
  if (c.SourceAux()) batch.source_slot = {0, 3, 2};
  if (c.source_feature) {
    batch.features.bottomRows(1).setZero();
    for (int b = 0; b < batch.size(); ++b) batch.features(c.FeatureDim() - 1, b * c.slots + b) = 1.0;
  }
  const MatD mask = SampleDropoutMask<double>(c.hidden, batch.size(), 0.3, &rng);
  const MatD up = RandomMat(3, batch.size(), &rng);
  BaselineCache<double> cache;
  BaselineForward(c, p, batch, &mask, &cache);
  EXPECT_EQ(c.PerBlockOffset(), head != 0 && head != 2 && head != 6 && head != 13);
  if (c.relation > 0) {
    EXPECT_EQ(cache.anchor_probs.rows(), c.slots);
  }
  BaselineBackward(c, p, batch, cache, &g, random_upstream ? &up : nullptr);
  ExpectGradientsMatch(p.List(), g.List(), [&] {
    BaselineCache<double> cc;
    const double loss = BaselineForward(c, p, batch, &mask, &cc);
    return random_upstream ? (cc.prediction.array() * up.array()).sum() : loss;
  });
}
INSTANTIATE_TEST_SUITE_P(LossAndRandomUpstream, AutoGrad, ::testing::Combine(::testing::Bool(), ::testing::Values(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13)));

TEST(Auto, TheSourceAuxLossAddsTheMovedBlocksCrossEntropyAndLeavesThePredictionAlone) {
  BaselineConfig c = TinyConfig();
  c.board_features = 4;
  MakeAuto(&c, false);
  c.readout = MixtureReadout::kMean;
  c.source_aux = 0.6;
  Rng rng(41);
  BaselineParams<double> p;
  p.Init(c, &rng);
  ASSERT_EQ(p.aux_query.w.rows(), c.board_features);
  auto batch = TinyBatch(c, &rng);
  BaselineCache<double> without, with;
  const double base = BaselineForward(c, p, batch, static_cast<const MatD*>(nullptr), &without);
  EXPECT_EQ(without.aux_probs.size(), 0) << "no labels, no auxiliary loss";
  batch.source_slot = {1, 0, 3};
  const double total = BaselineForward(c, p, batch, static_cast<const MatD*>(nullptr), &with);
  double ce = 0;
  for (int b = 0; b < batch.size(); ++b) {
    EXPECT_NEAR(with.aux_probs.col(b).sum(), 1.0, 1e-12);
    EXPECT_EQ(with.aux_probs.col(b).tail(2).norm(), 0.0) << "padded slots get no weight";
    ce -= std::log(with.aux_probs(batch.source_slot[b], b));
  }
  EXPECT_GT(ce, 0.0);
  EXPECT_NEAR(total - base, c.source_aux * ce / batch.size(), 1e-12);
  EXPECT_EQ(with.prediction, without.prediction);
  BaselineConfig off = c;
  off.source_aux = 0;
  BaselineParams<double> q;
  q.Resize(off);
  EXPECT_EQ(q.aux_query.w.size(), 0) << "off: the model holds no auxiliary query";
  off = c;
  off.liftable_only = true;
  EXPECT_FALSE(off.SourceAux()) << "a liftable-only head has none";
}

TEST(Auto, SourceLossIsTheCrossEntropyOfTheGoldBlockAndPredictsTheLikeliestBlock) {
  BaselineConfig c = TinyConfig();
  c.board_features = 4;
  MakeAuto(&c, true);
  Rng rng(41);
  BaselineParams<double> p;
  p.Init(c, &rng);
  auto batch = TinyBatch(c, &rng);
  for (int b = 0; b < batch.size(); ++b)
    for (int k = 0; k < 4; ++k) batch.world.col(b * c.slots + k) << 0.4 * k - 0.6, 0.0762, 0.3 * b;  // 2.6 blocks apart
  batch.gold = batch.world(Eigen::all, std::vector<int>{2, c.slots + 0, 2 * c.slots + 3});  // gold blocks 2, 0, 3
  BaselineCache<double> cache;
  const double loss = BaselineForward(c, p, batch, nullptr, &cache);
  double ce = 0;
  const int gold[] = {2, 0, 3};
  for (int b = 0; b < batch.size(); ++b) {
    ce -= std::log(cache.block_probs(gold[b], b));
    int best = 0;
    for (int k = 1; k < 4; ++k)
      if (cache.block_probs(k, b) > cache.block_probs(best, b)) best = k;
    EXPECT_EQ(cache.chosen[static_cast<size_t>(b)], best);
    EXPECT_EQ(cache.prediction.col(b), batch.world.col(b * c.slots + best)) << "no offset: exactly the block";
    EXPECT_EQ(cache.block_probs(4, b) + cache.block_probs(5, b), 0.0) << "absent slots";
  }
  EXPECT_NEAR(loss, ce / batch.size(), 1e-9) << "the other blocks are 2.6 blocks = 10 sigma away";
}

TEST(Auto, TheReadoutLossAddsTheWeightedDistanceOfTheReadoutToGoldInBlockLengths) {
  BaselineConfig c = TinyConfig();
  c.board_features = 4;
  MakeAuto(&c, false);
  c.readout = MixtureReadout::kMean;
  Rng rng(43);
  BaselineParams<double> p;
  p.Init(c, &rng);
  const auto batch = TinyBatch(c, &rng);
  BaselineCache<double> plain, with;
  const double nll = BaselineForward(c, p, batch, nullptr, &plain);
  c.readout_loss = 0.5;
  const double loss = BaselineForward(c, p, batch, nullptr, &with);
  double distance = 0;  // block lengths
  for (int b = 0; b < batch.size(); ++b) distance += (with.prediction.col(b) - batch.gold.col(b)).norm() / kBlockSide;
  EXPECT_GT(distance, 1.0);
  EXPECT_EQ(with.prediction, plain.prediction) << "the loss does not change the prediction";
  EXPECT_NEAR(loss - nll, 0.5 * distance / batch.size(), 1e-3) << "up to the smoothing at 0";
}

TEST(Auto, PaddedSlotsAreRefused) {
  BaselineConfig c = TinyConfig();
  MakeAuto(&c, false);
  c.absent_slots = AbsentSlots::kBiskPadding;
  BaselineParams<double> p;
  Rng rng(1);
  EXPECT_THROW(p.Init(c, &rng), std::invalid_argument);
}

TEST(BlockFeatures, RelationalDescribeRowsColumnsNeighboursAndStacks) {
  // Bottom row (z = -0.5): blocks 0, 1, 2 left to right, 1 and 2 touching; block 3 on block 2;
  // top row (z = 0.5): block 4 alone.
  World w;
  w.num_blocks = 5;
  const double s = kBlockSide, y = s / 2;
  w.xyz.col(0) << -0.6, y, -0.5;
  w.xyz.col(1) << 0.0, y, -0.5;
  w.xyz.col(2) << s, y, -0.5;
  w.xyz.col(3) << s, y + s, -0.5;
  w.xyz.col(4) << 0.3, y, 0.5;
  const Eigen::MatrixXf f = BlockFeatures(w, 6, BlockFeatureSet::kRelational);
  ASSERT_EQ(f.rows(), kRelationalFeatureDim);
  EXPECT_EQ(f.topRows(kBlockFeatureDim), BlockFeatures(w, 6)) << "the basic features come first";
  for (int k : {0, 1, 2, 3}) {
    EXPECT_EQ(f(10, k), 0.0f) << "block " << k << " is in the bottom row";
    EXPECT_EQ(f(11, k), 1.0f);
    EXPECT_EQ(f(12, k), 0.0f);
  }
  EXPECT_EQ(f(10, 4), 1.0f);
  EXPECT_EQ(f(12, 4), 1.0f) << "top row";
  EXPECT_EQ(f(17, 0), 1.0f) << "block 0 is the first of its row";
  EXPECT_EQ(f(18, 0), 0.0f);
  EXPECT_EQ(f(18, 2), 1.0f) << "block 2 is the last of its row (block 3 is on it, not beside it)";
  EXPECT_EQ(f(18, 3), 1.0f);
  EXPECT_EQ(f(16, 1), 0.5f) << "block 1 is in the middle of its row";
  EXPECT_EQ(f(17, 4) + f(18, 4), 0.0f) << "alone in its row: neither first nor last";
  EXPECT_EQ(f(23, 1), 1.0f) << "block 2 touches block 1 on the right";
  EXPECT_EQ(f(22, 2), 1.0f);
  EXPECT_EQ(f(22, 1) + f(22, 0) + f(23, 0), 0.0f) << "block 0 is 4 blocks from block 1";
  EXPECT_EQ(f(14, 0), 1.0f) << "leftmost column";
  EXPECT_EQ(f(15, 4), 1.0f) << "block 4 (x = 0.3) is the rightmost column";
  EXPECT_EQ(f(15, 2), 0.0f);
  EXPECT_EQ(f(13, 2), f(13, 3)) << "a stack is one column";
  EXPECT_EQ(f(29, 2), 1.0f) << "in the tallest stack";
  EXPECT_EQ(f(29, 3), 1.0f);
  EXPECT_EQ(f(29, 0), 0.0f);
  EXPECT_NEAR(f(28, 1), s / 0.8, 1e-6) << "nearest other stack one block away";
  EXPECT_EQ(f.col(5).norm(), 0.0f) << "empty slot";
}

TEST(Baseline, BiskPaddingFillsAbsentSlotsWithMinusOneAndWeighsThem) {
  BaselineModel m;
  m.config = TinyConfig();
  m.config.vocab = 3;
  Example ex;
  ex.instruction = "a b";
  ex.world.num_blocks = 2;
  ex.world.xyz.col(0) << 0.1, 0.0762, 0.2;
  ex.world.xyz.col(1) << -0.3, 0.0762, 0.4;
  ex.source = ex.world.xyz.col(0);
  ex.target << 0.5, 0.0762, 0.5;
  m.vocabulary = Vocabulary::Build({{"a", "b"}}, 1);
  const BaselineBatch<float> masked = MakeBatch(m.vocabulary, {&ex}, Quantity::kSource, m.config);
  EXPECT_EQ(masked.slot_mask.sum(), 2.0f);
  EXPECT_EQ(masked.world.col(5).norm(), 0.0f);
  MakeBiskFaithful(&m.config);
  const BaselineBatch<float> padded = MakeBatch(m.vocabulary, {&ex}, Quantity::kSource, m.config);
  EXPECT_EQ(padded.slot_mask.sum(), static_cast<float>(m.config.slots)) << "no mask";
  for (int k = 2; k < m.config.slots; ++k)
    EXPECT_EQ(padded.world.col(k), Eigen::Vector3f::Constant(-1.0f)) << "slot " << k;
  EXPECT_EQ(padded.world.col(1), ex.world.xyz.col(1).cast<float>());
  BaselineParams<float> p;
  Rng rng(3);
  p.Init(m.config, &rng);
  BaselineCache<float> cache;
  BaselineForward(m.config, p, padded, nullptr, &cache);
  EXPECT_GT(cache.block_probs(5, 0), 0.0f) << "a padded slot gets weight in the unmasked softmax";
}

TEST(BlockFeatures, DescribeStacksAndRanks) {
  World w;
  w.num_blocks = 3;
  w.xyz.col(0) << -0.4, 0.0762, 0.0;
  w.xyz.col(1) << 0.4, 0.0762, 0.0;
  w.xyz.col(2) << 0.4, 0.2286, 0.0;  // on block 1
  const Eigen::MatrixXf f = BlockFeatures(w, 5);
  EXPECT_FLOAT_EQ(f(3, 1), 0.0f) << "block 1 is covered";
  EXPECT_FLOAT_EQ(f(3, 2), 1.0f);
  EXPECT_FLOAT_EQ(f(2, 2), 1.0f) << "level 1";
  EXPECT_FLOAT_EQ(f(5, 0), 0.0f) << "leftmost";
  EXPECT_FLOAT_EQ(f(4, 1), 2.0f / 5.0f) << "stack of 2";
  EXPECT_EQ(f.col(4).norm(), 0.0f) << "empty slot";
}

TEST(Baseline, PaddedSlotsGetNoWeightAndPredictionIsReferencePlusOffset) {
  const BaselineConfig c = TinyConfig();
  Rng rng(12);
  BaselineParams<double> p;
  p.Init(c, &rng);
  const auto batch = TinyBatch(c, &rng);
  BaselineCache<double> cache;
  BaselineForward(c, p, batch, nullptr, &cache);
  for (int b = 0; b < batch.size(); ++b) {
    EXPECT_EQ(cache.block_probs(4, b), 0.0);
    EXPECT_EQ(cache.block_probs(5, b), 0.0);
    const Eigen::Vector3d ref = batch.world.middleCols(b * c.slots, c.slots) * cache.block_probs.col(b);
    const Eigen::Vector3d off = p.offsets * cache.dir_probs.col(b);
    EXPECT_LT((cache.prediction.col(b) - ref - off).norm(), 1e-12);
  }
}

TEST(Baseline, PaddingDoesNotChangeAPrediction) {
  // A sequence predicts the same alone as beside a longer one (right padding + true length).
  const BaselineConfig c = TinyConfig();
  Rng rng(13);
  BaselineParams<double> p;
  p.Init(c, &rng);
  auto batch = TinyBatch(c, &rng);
  BaselineCache<double> all, alone;
  BaselineForward(c, p, batch, nullptr, &all);
  BaselineBatch<double> one;
  one.tokens = {batch.tokens[1]};
  one.world = batch.world.middleCols(c.slots, c.slots);
  one.slot_mask = batch.slot_mask.col(1);
  one.gold = batch.gold.col(1);
  BaselineForward(c, p, one, nullptr, &alone);
  EXPECT_LT((all.prediction.col(1) - alone.prediction.col(0)).norm(), 1e-12);
}

TEST(Baseline, TabulatedInferenceEqualsTheTrainingForward) {
  BaselineModel m;
  m.config = TinyConfig();
  Rng rng(15);
  m.params.Init(m.config, &rng);
  BaselineBatch<float> batch;
  batch.tokens = {{1, 2, 3}, {4, 5, 6, 1, 2}, {3}};
  batch.world = RandomMat(3, m.config.slots * 3, &rng, 0.8).cast<float>();
  batch.slot_mask = MatF::Ones(m.config.slots, 3);
  batch.gold = MatF::Zero(3, 3);
  BaselineCache<float> a, b;
  BaselineForward(m.config, m.params, batch, static_cast<const MatF*>(nullptr), &a);
  MatF word_gates = m.params.lstm.wx * m.params.embedding.table;
  word_gates.colwise() += m.params.lstm.b.col(0);
  BaselineForwardTabulated(m.config, m.params, word_gates, batch, &b);
  EXPECT_LT((a.prediction - b.prediction).cwiseAbs().maxCoeff(), 1e-5);
}

TEST(Auto, WordAttentionPredictsTheSameThroughThePredictorAloneAndInABatch) {
  // The single-instruction engine keeps only the last hidden state; an attention model must not use it.
  BaselineModel m;
  m.config = TinyConfig();
  m.config.board_features = 4;
  MakeAuto(&m.config, false);
  m.config.attention = true;
  m.vocabulary = Vocabulary::Build({{"move", "the", "left", "block", "up"}}, 1);
  m.config.vocab = m.vocabulary.size();
  Rng rng(17);
  m.params.Init(m.config, &rng);
  m.params.attention *= 20.0;  // sharp enough that dropping it would change the prediction
  World w;
  w.num_blocks = 4;
  for (int k = 0; k < 4; ++k) w.xyz.col(k) << 0.3 * k - 0.4, 0.0762, 0.1 * k;
  const Example a = ExampleFor(w, "move the left block up"), b = ExampleFor(w, "the block");
  const auto check = [&](const BaselineModel& model, const BaselineModel& without, const char* what) {
    const BaselinePredictor predictor(model, 2);
    const Eigen::Vector3d one = predictor.Predict(w, "move the left block up");
    const Eigen::Matrix3Xd batch = predictor.Predict(std::vector<const Example*>{&a, &b});
    EXPECT_LT((one - batch.col(0)).norm(), 1e-5) << what;
    EXPECT_GT((BaselinePredictor(without).Predict(w, "move the left block up") - one).norm(), 1e-4) << what << " changes it";
  };
  BaselineModel plain = m;
  plain.config.attention = false;
  plain.params.attention.resize(0, 0);
  check(m, plain, "word attention");
  // The direction head's own attention alone (a target with per-block offsets).
  BaselineModel dir = plain;
  dir.config.direction_attention = true;
  dir.params.direction_attention = 20.0 * MatF::Random(1, dir.config.hidden);
  check(dir, plain, "direction attention");
}

TEST(Auto, TheMeanReadoutsBreakdownNamesTheLikeliestBlock) {
  // What a move grasps: the mean of two likely blocks is a point between them, not a block.
  BaselineModel m;
  m.config = TinyConfig();
  m.config.board_features = 4;
  MakeAuto(&m.config, true);
  m.config.readout = MixtureReadout::kMean;
  m.vocabulary = Vocabulary::Build({{"move", "the", "left", "block"}}, 1);
  m.config.vocab = m.vocabulary.size();
  Rng rng(19);
  m.params.Init(m.config, &rng);
  World w;
  w.num_blocks = 4;
  for (int k = 0; k < 4; ++k) w.xyz.col(k) << 0.3 * k - 0.4, 0.0762, 0.1 * k;
  const auto d = BaselinePredictor(m).PredictBreakdown(w, "move the left block");
  Eigen::Index best = 0;
  d.block_probs.head(4).maxCoeff(&best);
  ASSERT_TRUE(d.likeliest.has_value());
  EXPECT_LT((*d.likeliest - w.xyz.col(best)).norm(), 1e-6) << "the source has no offset: exactly the block";
  EXPECT_GT((d.prediction - *d.likeliest).norm(), 1e-3) << "the mean readout hedges between the blocks";
  BaselineModel regression = m;
  regression.config.objective = HeadObjective::kRegression;
  EXPECT_FALSE(BaselinePredictor(regression).PredictBreakdown(w, "move the left block").likeliest.has_value());
}

TEST(Auto, TheMirrorAveragedReadoutIsTheMeanOfBothPassesAndCommutesWithTheMirror) {
  for (const bool source : {true, false}) {
    BaselineModel m;
    m.config = TinyConfig();
    m.config.board_features = 4;
    MakeAuto(&m.config, source);
    m.config.readout = MixtureReadout::kMean;
    m.vocabulary = Vocabulary::Build({{"move", "the", "left", "right", "block", "of", "it", "put"}}, 1);
    m.config.vocab = m.vocabulary.size();
    Rng rng(23);
    m.params.Init(m.config, &rng);
    Example ex;
    ex.world.num_blocks = 5;
    for (int k = 0; k < 5; ++k) ex.world.xyz.col(k) << 0.27 * k - 0.5, 0.0762, 0.13 * k - 0.2;
    ex.instruction = "put the left block right of the right block";
    const Example mirrored = MirrorExample(ex);
    ASSERT_NE(mirrored.instruction, ex.instruction);
    const Eigen::Vector3d flip(-1, 1, 1);
    const Eigen::Vector3d direct = BaselinePredictor(m).Predict({&ex}).col(0);
    const Eigen::Vector3d back = BaselinePredictor(m).Predict({&mirrored}).col(0);
    ASSERT_GT((direct - flip.cwiseProduct(back)).norm(), 1e-4) << "an untrained model is not mirror-symmetric";
    BaselineModel avg = m;
    avg.config.mirror_average = true;
    const BaselinePredictor predictor(avg);
    const Eigen::Vector3d both = predictor.Predict({&ex}).col(0);
    EXPECT_LT((both - 0.5 * (direct + flip.cwiseProduct(back))).norm(), 1e-9) << "source " << source;
    // The mirror image's averaged prediction is this one's mirror image.
    EXPECT_LT((predictor.Predict({&mirrored}).col(0) - flip.cwiseProduct(both)).norm(), 1e-9) << "source " << source;
    // The breakdown and the single-instruction path agree with the batch.
    const auto d = predictor.PredictBreakdown(ex.world, ex.instruction);
    EXPECT_LT((d.prediction - both).norm(), 1e-6);
    EXPECT_NEAR(d.block_probs.sum(), 1.0, 1e-5);
    ASSERT_TRUE(d.likeliest.has_value());
    Eigen::Index best = 0;
    d.block_probs.maxCoeff(&best);
    if (source) {
      EXPECT_LT((*d.likeliest - ex.world.xyz.col(best)).norm(), 1e-6) << "a source proposal is its block";
    }
    // Every slot's proposal: one pass's mean readout is their mixture; the averaged ones are the
    // two passes' mean, the likeliest among them.
    const auto plain = BaselinePredictor(m).PredictBreakdown(ex.world, ex.instruction);
    ASSERT_EQ(plain.proposals.cols(), m.config.slots);
    EXPECT_LT((plain.proposals * plain.block_probs - direct).norm(), 1e-6) << "source " << source;
    const auto back_parts = BaselinePredictor(m).PredictBreakdown(mirrored.world, mirrored.instruction);
    ASSERT_EQ(d.proposals.cols(), m.config.slots);
    EXPECT_LT((d.proposals - 0.5 * (plain.proposals + flip.asDiagonal() * back_parts.proposals)).norm(), 1e-6);
    EXPECT_LT((d.proposals.col(best) - *d.likeliest).norm(), 1e-9);
    // The readout is recorded in the model file.
    const auto path = blocks::testing::FreshTemp("blocks_mirror_average_", "model.blkm");
    SaveBaselineModel(path, avg);
    EXPECT_TRUE(LoadBaselineModel(path).config.mirror_average);
    std::filesystem::remove(path);
  }
}

TEST(Auto, TheTargetReadsTheMovedBlockFromTheSourceModelNeverFromTheGold) {
  const auto vocab = Vocabulary::Build({{"move", "the", "left", "block", "onto", "right", "one"}}, 1);
  BaselineModel source, target;
  for (BaselineModel* m : {&source, &target}) {
    m->config = TinyConfig();
    m->config.board_features = 4;
    MakeAuto(&m->config, m == &source);
    m->config.readout = MixtureReadout::kMean;
    m->predicts = m == &source ? Quantity::kSource : Quantity::kTarget;
    m->vocabulary = vocab;
    m->config.vocab = vocab.size();
  }
  target.config.source_feature = true;
  Rng rng(29);
  source.params.Init(source.config, &rng);
  target.params.Init(target.config, &rng);
  target.params.feature.w *= 4.0;  // the moved block's feature matters
  Example ex;
  ex.world.num_blocks = 5;
  for (int k = 0; k < 5; ++k) ex.world.xyz.col(k) << 0.25 * k - 0.5, 0.0762, 0.11 * k - 0.2;
  ex.instruction = "move the left block onto the right one";
  ex.source = ex.world.xyz.col(3);
  // Training batches mark the gold source's slot.
  const auto batch = MakeBatch(vocab, {&ex}, Quantity::kTarget, target.config);
  const int last = target.config.FeatureDim() - 1;
  ASSERT_EQ(last, kRelationalFeatureDim);
  for (int k = 0; k < target.config.slots; ++k) EXPECT_EQ(batch.features(last, k), k == 3 ? 1.0f : 0.0f) << k;
  // Prediction needs the source model and reads its likeliest block, whatever the example's gold.
  EXPECT_THROW(BaselinePredictor{target}, std::invalid_argument);
  const BaselinePredictor source_predictor(source);
  const BaselinePredictor predictor(target, 1, &source_predictor);
  const Eigen::Vector3d moved = *source_predictor.PredictBreakdown(ex.world, ex.instruction).likeliest;
  Example as_predicted = ex;
  as_predicted.source = moved;
  BaselineCache<float> cache;
  BaselineForward(target.config, target.params, MakeBatch(vocab, {&as_predicted}, Quantity::kTarget, target.config),
                  nullptr, &cache);
  const Eigen::Vector3d p = predictor.Predict({&ex}).col(0);
  EXPECT_LT((p - cache.prediction.col(0).cast<double>()).norm(), 1e-6);
  for (int k = 0; k < 5; ++k) {
    Example other = ex;
    other.source = ex.world.xyz.col(k);
    EXPECT_EQ(predictor.Predict({&other}).col(0), p) << "the gold source (slot " << k << ") is never read";
  }
  // The feature is not inert: another moved block, another target.
  Example elsewhere = as_predicted;
  elsewhere.source = ex.world.xyz.col((moved - ex.world.xyz.col(0)).norm() < 1e-4 ? 1 : 0);
  BaselineForward(target.config, target.params, MakeBatch(vocab, {&elsewhere}, Quantity::kTarget, target.config),
                  nullptr, &cache);
  EXPECT_GT((p - cache.prediction.col(0).cast<double>()).norm(), 1e-5);
  EXPECT_THROW(BaselinePredictor(target, 1, &predictor), std::invalid_argument) << "a target predictor is no source";
}

TEST(Auto, LandmarksJoinTheBlocksAsReferencesInTheFreeSlots) {
  BaselineConfig c = TinyConfig();
  c.slots = kMaxBlocks;
  c.board_features = 4;
  MakeAuto(&c, false);
  c.landmarks = true;
  c.source_feature = true;
  ASSERT_EQ(c.FeatureDim(), kRelationalFeatureDim + 2);
  const auto vocab = Vocabulary::Build({{"put", "it", "in", "the", "centre"}}, 1);
  Example ex;
  ex.world.num_blocks = 4;
  for (int k = 0; k < 4; ++k) ex.world.xyz.col(k) << 0.3 * k - 0.4, 0.0762, -0.1 * k;
  ex.instruction = "put it in the centre";
  ex.source = ex.world.xyz.col(2);
  const auto batch = MakeBatch(vocab, {&ex}, Quantity::kTarget, c);
  for (int j = 0; j < kNumLandmarks; ++j) {
    const int slot = 4 + j;
    EXPECT_EQ(batch.slot_mask(slot, 0), 1.0f) << "landmark " << j << " can be chosen";
    EXPECT_NEAR(batch.world(0, slot), kLandmarkSpan * (j % 3 - 1), 1e-6);
    EXPECT_NEAR(batch.world(1, slot), kBlockSide / 2, 1e-6) << "on the table";
    EXPECT_NEAR(batch.world(2, slot), kLandmarkSpan * (j / 3 - 1), 1e-6);
    EXPECT_EQ(batch.features(c.LandmarkFeatureRow(), slot), 1.0f);
    EXPECT_EQ(batch.features(c.SourceFeatureRow(), slot), 0.0f) << "a landmark is never the moved block";
  }
  EXPECT_EQ(batch.world.col(8), Eigen::Vector3f(0.0f, static_cast<float>(kBlockSide / 2), 0.0f)) << "the centre";
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(batch.features(c.LandmarkFeatureRow(), k), 0.0f) << "block " << k << " is no landmark";
    EXPECT_EQ(batch.features(c.SourceFeatureRow(), k), k == 2 ? 1.0f : 0.0f);
  }
  for (int slot = 4 + kNumLandmarks; slot < c.slots; ++slot) EXPECT_EQ(batch.slot_mask(slot, 0), 0.0f) << slot;
  // A board too full for the landmarks is refused with its numbers, not overwritten.
  ex.world.num_blocks = c.slots - kNumLandmarks + 1;
  try {
    MakeBatch(vocab, {&ex}, Quantity::kTarget, c);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("landmarks"), std::string::npos) << e.what();
  }
}

TEST(Baseline, EmptyInstructionIsRejectedWithAClearError) {
  BaselineModel m;
  m.config = TinyConfig();
  m.config.vocab = m.vocabulary.size();
  Rng rng(14);
  m.params.Init(m.config, &rng);
  const BaselinePredictor predictor(m);
  World w;
  w.num_blocks = 1;
  try {
    predictor.Predict(w, "   ");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("empty instruction"), std::string::npos) << e.what();
  }
  // Unknown words are documented handling: they map to <unk> and predict normally.
  const Eigen::Vector3d p = predictor.Predict(w, "zyzzyva quux");
  EXPECT_TRUE(p.allFinite());
  w.xyz(0, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(predictor.Predict(w, "move it"), std::invalid_argument);
}

}  // namespace test_baseline
}  // namespace blocks::learn
