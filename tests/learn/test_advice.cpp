// The advice language, the grounding models (gradients, understanding) and the fused M5 model.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <set>

#include "data_dir.h"
#include "blocks/learn/advice_model.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/train.h"
#include "gradcheck.h"
#include "temp_dir.h"

namespace blocks::learn {
namespace test_advice {

using testing::ExpectGradientsMatch;
using testing::RandomMat;

TEST(AdviceLanguage, QuadrantsAndHalvesPartitionTheBoard) {
  Rng rng(1);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d p(rng.Uniform(-0.8, 0.8), 0.0762, rng.Uniform(-0.8, 0.8));
    EXPECT_TRUE(RegionOf(QuadrantOf(p)).Contains(p));
    EXPECT_NE(RegionOf(RegionName::kLeft).Contains(p) && p.x() != 0, RegionOf(RegionName::kRight).Contains(p) && p.x() != 0);
  }
  EXPECT_EQ(QuadrantOf({-0.3, 0, 0.4}), RegionName::kUpperLeft) << "top is +z";
  EXPECT_EQ(QuadrantOf({0.3, 0, -0.4}), RegionName::kLowerRight);
  const Region r = PointCentredRegion({0.75, 0, -0.1});
  EXPECT_DOUBLE_EQ(r.x_max, 0.8) << "clamped to the board";
  EXPECT_DOUBLE_EQ(r.x_max - r.x_min, 0.8) << "quadrant-sized";
  EXPECT_DOUBLE_EQ(r.z_min, -0.5);
  EXPECT_TRUE(Follows(Direction::kDown, {0, 0, 0.2}, {0, 0, 0.1}));
  EXPECT_FALSE(Follows(Direction::kLeft, {0, 0, 0}, {0.1, 0, 0}));
}

TEST(AdviceLanguage, TestParaphrasesAreDisjointFromTrainingTemplates) {
  const auto train = AllRestrictiveSentences(SentenceSet::kTrain);
  const auto test = AllRestrictiveSentences(SentenceSet::kTest);
  const std::set<std::string> a(train.begin(), train.end());
  for (const auto& s : test) EXPECT_EQ(a.count(s), 0u) << s;
  Rng rng(2);
  const std::string s = RestrictiveSentence(RegionName::kLowerLeft, Quantity::kTarget, SentenceSet::kTrain, &rng);
  EXPECT_TRUE(s.find("lower left") != std::string::npos || s.find("bottom left") != std::string::npos) << s;
  const auto ctrain = AllCorrectiveSentences(SentenceSet::kTrain);
  const std::set<std::string> ca(ctrain.begin(), ctrain.end());
  for (const auto& c : AllCorrectiveSentences(SentenceSet::kTest)) EXPECT_EQ(ca.count(c), 0u) << c;
}

GroundingConfig TinyGrounding(GroundingKind kind) {
  GroundingConfig c;
  c.kind = kind;
  c.vocab = 6;
  c.embed = 3;
  c.hidden = 4;
  c.fc = 5;
  c.coordinate_scale = 2.0;
  return c;
}

GroundingBatch<double> TinyGroundingBatch(Rng* rng) {
  GroundingBatch<double> b;
  b.tokens = {{1, 2, 3}, {4, 5}};
  b.points = RandomMat(3, 5, rng, 0.8);
  b.owner = {0, 0, 1, 1, 1};
  b.label = {1, 0, 0, 1, 1};  // restrictive labels; as corrective: up, down, up, down, down
  b.corrective_goal = RandomMat(3, 5, rng, 0.8);
  return b;
}

// (kind, random upstream gradient, number values)
class GroundingGrad : public ::testing::TestWithParam<std::tuple<GroundingKind, bool, bool>> {};

TEST_P(GroundingGrad, MatchesFiniteDifferences) {
  GroundingConfig c = TinyGrounding(std::get<0>(GetParam()));
  const bool random_upstream = std::get<1>(GetParam());
  if (std::get<2>(GetParam())) {
    c.centred_squares = c.number_values = true;
    c.word_value.assign(static_cast<size_t>(c.vocab), 0.0);
    c.word_value[2] = 0.575;  // "23"
    c.word_value[4] = -1.0;   // "-40"
    c.word_value[5] = 0.025;  // "1"
  }
  Rng rng(c.number_values ? 4 : c.kind == GroundingKind::kCorrective ? 5 : 3);  // (a draw whose sentence features are not all rectified away)
  GroundingParams<double> p, g;
  p.Init(c, &rng);
  g.Resize(c);
  const auto b = TinyGroundingBatch(&rng);
  GroundingCache<double> cache;
  GroundingForward(c, p, b, &cache);
  const MatD up = RandomMat(c.outputs(), 5, &rng);
  GroundingBackward(c, p, b, cache, &g, random_upstream ? &up : nullptr);
  // The sentence path is checked only where gradient reaches it.
  ASSERT_GT(g.embedding.table.norm(), 1e-4);
  if (c.number_values) {
    ASSERT_GT(g.number.norm(), 1e-4);
  }
  ExpectGradientsMatch(p.List(), g.List(), [&] {
    GroundingCache<double> cc;
    const double loss = GroundingForward(c, p, b, &cc);
    return random_upstream ? (cc.out.array() * up.array()).sum() : loss;
  });
}
INSTANTIATE_TEST_SUITE_P(BothKinds, GroundingGrad,
                         ::testing::Values(std::make_tuple(GroundingKind::kRestrictive, false, false),
                                           std::make_tuple(GroundingKind::kRestrictive, true, false),
                                           std::make_tuple(GroundingKind::kCorrective, false, false),
                                           std::make_tuple(GroundingKind::kCorrective, true, false),
                                           std::make_tuple(GroundingKind::kRestrictive, false, true),  // numbers are a square's
                                           std::make_tuple(GroundingKind::kRestrictive, true, true)));

// A briefly trained restrictive model, shared by the tests below (a few seconds).
const GroundingModel& SmallGrounding() {
  static const GroundingModel m = [] {
    GroundingTrainConfig tc;
    tc.steps = 600;
    tc.coordinate_scale = 50;
    return TrainGrounding(GroundingKind::kRestrictive, tc, nullptr);
  }();
  return m;
}

TEST(Grounding, ShortTrainingAlreadyGroundsHeldOutParaphrases) {
  const auto e = EvaluateGrounding(SmallGrounding(), SentenceSet::kTest, 4000, 5);
  EXPECT_GT(e.accuracy, 0.9) << "600 steps; the full run is measured by `blocks eval-grounding`";
}

TEST(Grounding, ASentenceIsReadOnceAndAPointsValueDoesNotDependOnTheOthers) {
  const auto& m = SmallGrounding();
  const GroundedAdvice a(m, "The target is in the upper right.");
  ASSERT_TRUE(a.understood()) << a.reason();
  EXPECT_EQ(a.features(), AdviceFeatures(m, a.text())) << "the features the end-to-end model reads";
  const Eigen::Vector3d p(0.31, 0.0762, 0.42), q(-0.5, 0.2286, 0.1);
  const double alone = a.InsideProbability({p})[0];
  EXPECT_EQ(a.InsideProbability({q, p, q, q, q})[1], alone);
  EXPECT_EQ(Ground(m, a.text(), p).inside_probability, alone);
  EXPECT_THROW(a.Corrected({p}), std::invalid_argument) << "a restrictive reading names no direction";
  EXPECT_THROW(a.InsideProbability({Eigen::Vector3d(0, NAN, 0)}), std::invalid_argument);
  // The image overlay reads the same value: the upper right quadrant's cells.
  const auto cells = RegionCells(a, 16);
  EXPECT_GT(cells.size(), 40u);
  for (const auto& c : cells) EXPECT_GT(c.x_max + c.z_max, 0.0);
}

TEST(Grounding, AKeptReadingIsTheFreshReadingAndTheCacheIsBounded) {
  const auto& m = SmallGrounding();
  const GroundedAdviceCache kept(m);
  const std::string text = "The target is in the upper right.";
  const auto a = kept.Read(text);
  EXPECT_EQ(kept.Read(text).get(), a.get()) << "read once";
  const GroundedAdvice fresh(m, text);
  EXPECT_EQ(a->features(), fresh.features());
  const std::vector<Eigen::Vector3d> pts = {{0.31, 0.0762, 0.42}, {-0.5, 0.2286, 0.1}};
  EXPECT_EQ(a->InsideProbability(pts), fresh.InsideProbability(pts));
  EXPECT_NE(kept.Read("In the lower left.")->InsideProbability(pts), a->InsideProbability(pts)) << "keyed by text";
  EXPECT_FALSE(kept.Read("florp")->understood()) << "what is not understood is kept as it is read";
  for (size_t i = 0; i < GroundedAdviceCache::kMaxReadings + 10; ++i) kept.Read("Left " + std::to_string(i) + ".");
  EXPECT_LE(kept.size(), GroundedAdviceCache::kMaxReadings);
  EXPECT_NE(kept.Read(text).get(), a.get()) << "emptied once full, then read again";
  EXPECT_EQ(kept.Read(text)->InsideProbability(pts), fresh.InsideProbability(pts));
}

// A grounding run interrupted after a checkpoint and resumed ends with the very parameters of an
// uninterrupted one; a checkpoint of another configuration is refused by name.
TEST(Grounding, AnInterruptedRunResumesFromItsCheckpointExactly) {
  GroundingTrainConfig tc;
  tc.steps = 60;
  tc.centred_squares = true;
  tc.number_values = true;
  tc.square_sampling = SquareSampling::kSymmetric;
  tc.square_word_dropout = 0.2;
  tc.final_lr_fraction = 0.1;  // the schedule depends on the step
  const auto dir = blocks::testing::FreshTemp("blocks_grounding_ckpt_", "dir");
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const auto ckpt = dir / "run.ckpt";
  std::vector<double> full_losses, resumed_losses;
  const GroundingModel full = TrainGrounding(GroundingKind::kRestrictive, tc,
                                             [&](int64_t, double loss, double) { full_losses.push_back(loss); }, 10);
  struct Stop {};
  try {
    TrainGrounding(GroundingKind::kRestrictive, tc, [&](int64_t step, double loss, double) {
      if (step == 50) throw Stop{};  // killed after the checkpoint of step 40
      resumed_losses.push_back(loss);
    }, 10, ckpt, 20);
    FAIL() << "not interrupted";
  } catch (const Stop&) {
  }
  ASSERT_TRUE(std::filesystem::exists(ckpt));
  resumed_losses.resize(4);  // steps 10-40; 50 is trained again
  const GroundingModel resumed = TrainGrounding(GroundingKind::kRestrictive, tc,
                                                [&](int64_t, double loss, double) { resumed_losses.push_back(loss); }, 10, ckpt, 20);
  EXPECT_EQ(resumed.steps, 60);
  EXPECT_EQ(resumed_losses, full_losses);
  EXPECT_EQ(GroundingFingerprint(resumed), GroundingFingerprint(full));
  GroundingTrainConfig other = tc;
  other.steps = 80;  // another schedule
  try {
    TrainGrounding(GroundingKind::kRestrictive, other, nullptr, 10, ckpt, 20);
    ADD_FAILURE() << "a checkpoint of another configuration was resumed";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("run.ckpt"), std::string::npos) << e.what();
  }
  EXPECT_THROW(TrainGrounding(GroundingKind::kRestrictive, tc, nullptr, 10, ckpt, 15), std::invalid_argument)
      << "checkpoints between reports";
  std::filesystem::remove_all(dir);
}

// The squares' second recipe (symmetric drawing, word dropout) is recorded in the file; a file of
// the first recipe has no such entry, and nonsense is refused by name.
TEST(Grounding, HowTheSquaresWereDrawnIsRecordedAndChecked) {
  GroundingTrainConfig tc;
  tc.steps = 20;
  tc.square_sampling = SquareSampling::kSymmetric;
  EXPECT_THROW(TrainGrounding(GroundingKind::kRestrictive, tc, nullptr), std::invalid_argument) << "no squares in the language";
  tc.centred_squares = true;
  tc.square_word_dropout = 1.0;
  EXPECT_THROW(TrainGrounding(GroundingKind::kRestrictive, tc, nullptr), std::invalid_argument);
  tc.square_word_dropout = 0.2;
  tc.square_sampling = SquareSampling::kBalanced;
  EXPECT_THROW(TrainGrounding(GroundingKind::kRestrictive, tc, nullptr), std::invalid_argument) << "dropout is the second recipe's";
  tc.square_sampling = SquareSampling::kSymmetric;
  const GroundingModel m = TrainGrounding(GroundingKind::kRestrictive, tc, nullptr);
  const auto dir = blocks::testing::FreshTemp("blocks_squares_", "dir");
  std::filesystem::create_directories(dir);
  SaveGroundingModel(dir / "a.blkm", m);
  const GroundingModel back = LoadGroundingModel(dir / "a.blkm");
  EXPECT_EQ(back.square_sampling, SquareSampling::kSymmetric);
  EXPECT_EQ(back.square_word_dropout, 0.2);
  EXPECT_EQ(GroundingFingerprint(back), GroundingFingerprint(m));
  SaveGroundingModel(dir / "b.blkm", SmallGrounding());
  EXPECT_EQ(ReadTensorFile(dir / "b.blkm").metadata.find("square_sampling"), std::string::npos);
  EXPECT_EQ(LoadGroundingModel(dir / "b.blkm").square_sampling, SquareSampling::kBalanced);
  for (const std::string& bad : {std::string("\"square_sampling\":\"sideways\""), std::string("\"square_word_dropout\":7")}) {
    TensorFile f = ReadTensorFile(dir / "a.blkm");
    const std::string key = bad.substr(0, bad.find(':'));
    const auto at = f.metadata.find(key);
    ASSERT_NE(at, std::string::npos) << f.metadata;
    f.metadata.replace(at, f.metadata.find_first_of(",}", at) - at, bad);
    WriteTensorFile(dir / "c.blkm", f);
    try {
      LoadGroundingModel(dir / "c.blkm");
      ADD_FAILURE() << bad << " was accepted";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("c.blkm"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(key.substr(1, key.size() - 2)), std::string::npos) << e.what();
    }
  }
  std::filesystem::remove_all(dir);
}

// A recipe's widths (the table's squares model is narrower than the quadrants') are the model's,
// kept by its file; a width out of range is refused by name.
TEST(Grounding, TheRecipesWidthsAreTheModelsAndItsFiles) {
  GroundingTrainConfig tc;
  tc.steps = 5;
  tc.embed = 8;
  tc.hidden = 12;
  tc.fc = 10;
  const GroundingModel m = TrainGrounding(GroundingKind::kRestrictive, tc, nullptr);
  EXPECT_EQ(m.config.embed, 8);
  EXPECT_EQ(m.config.hidden, 12);
  EXPECT_EQ(m.config.fc, 10);
  EXPECT_EQ(m.params.lstm.hidden(), 12);
  const auto dir = blocks::testing::FreshTemp("blocks_widths_", "dir");
  std::filesystem::create_directories(dir);
  SaveGroundingModel(dir / "a.blkm", m);
  const GroundingModel back = LoadGroundingModel(dir / "a.blkm");
  EXPECT_EQ(back.config.embed, 8);
  EXPECT_EQ(back.config.hidden, 12);
  EXPECT_EQ(back.config.fc, 10);
  EXPECT_EQ(GroundingFingerprint(back), GroundingFingerprint(m));
  std::filesystem::remove_all(dir);
  for (int GroundingTrainConfig::*width : {&GroundingTrainConfig::embed, &GroundingTrainConfig::hidden, &GroundingTrainConfig::fc}) {
    GroundingTrainConfig bad = tc;
    bad.*width = 0;
    EXPECT_THROW(TrainGrounding(GroundingKind::kRestrictive, bad, nullptr), std::invalid_argument);
  }
  tc.hidden = 5000;
  try {
    TrainGrounding(GroundingKind::kRestrictive, tc, nullptr);
    ADD_FAILURE() << "a 5,000-wide LSTM was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("hidden width 5000"), std::string::npos) << e.what();
  }
}

TEST(Grounding, UngroundableAdviceIsReportedNotUsed) {
  const auto& m = SmallGrounding();
  const Eigen::Vector3d p(0.3, 0.0762, 0.3);
  EXPECT_FALSE(Ground(m, "", p).understood);
  EXPECT_FALSE(Ground(m, "   ", p).understood);
  EXPECT_FALSE(Ground(m, std::string(300, 'a'), p).understood);
  const auto r = Ground(m, "florp the wibble", p);
  EXPECT_FALSE(r.understood);
  EXPECT_NE(r.reason.find("florp"), std::string::npos) << r.reason;
  const auto ok = Ground(m, "The target is in the upper right.", p);
  EXPECT_TRUE(ok.understood) << ok.reason;
  EXPECT_GT(ok.inside_probability, 0.5);
  EXPECT_LT(Ground(m, "In the lower left.", p).inside_probability, 0.5);
  EXPECT_THROW(AdviceFeatures(m, ""), std::invalid_argument);
}

// Following is only as good as the model's boundaries: a longer run than SmallGrounding's, with
// the full run's coordinate scale and learning-rate decay (see `blocks train grounding`).
const GroundingModel& FollowGrounding() {
  static const GroundingModel m = [] {
    GroundingTrainConfig tc;
    tc.steps = 3000;
    tc.coordinate_scale = 200;
    tc.final_lr_fraction = 0.01;
    return TrainGrounding(GroundingKind::kRestrictive, tc, nullptr);
  }();
  return m;
}

TEST(Grounding, FollowingAdviceMovesAPredictionIntoTheAdvisedQuadrant) {
  const GroundingModel& m = FollowGrounding();
  const double margin = 0.06;
  Rng rng(21);
  int moved = 0;
  for (int k = 0; k < 40; ++k) {
    const Eigen::Vector3d p(rng.Uniform(-0.75, 0.75), 0.0762, rng.Uniform(-0.75, 0.75));
    const RegionName q = std::array{RegionName::kUpperLeft, RegionName::kUpperRight, RegionName::kLowerLeft,
                                    RegionName::kLowerRight}[static_cast<size_t>(k % 4)];
    const std::string advice = RestrictiveSentence(q, Quantity::kTarget, SentenceSet::kTrain, &rng);
    const FollowResult f = FollowRestrictiveAdvice(GroundedAdvice(m, advice), p, margin);
    ASSERT_TRUE(f.understood) << advice << ": " << f.reason;
    const Region r = RegionOf(q);
    EXPECT_TRUE(r.Contains(f.point)) << advice << ": (" << p.transpose() << ") -> (" << f.point.transpose() << ")";
    EXPECT_EQ(f.point.y(), p.y()) << "the height is the network's";
    // Moved no farther than to the quadrant shrunk by the margin, give or take the model's fuzz,
    // its confidence band (kFollowConfidence; ~0.1 m wide after 3000 steps) and the grid; a point
    // already well inside stays.
    const Eigen::Vector3d nearest(std::clamp(p.x(), r.x_min + margin, r.x_max - margin), p.y(),
                                  std::clamp(p.z(), r.z_min + margin, r.z_max - margin));
    EXPECT_LT((f.point - p).norm(), (nearest - p).norm() + 0.15) << advice << ": (" << p.transpose() << ")";
    if ((nearest - p).norm() == 0 && std::abs(p.x()) > 0.25 && std::abs(p.z()) > 0.25) {
      EXPECT_FALSE(f.moved) << advice;
    }
    moved += f.moved;
  }
  EXPECT_GT(moved, 20) << "three in four random points start outside the advised quadrant";
  EXPECT_THROW(FollowRestrictiveAdvice(GroundedAdvice(m, "in the upper left"), Eigen::Vector3d(NAN, 0, 0)), std::invalid_argument);
  EXPECT_FALSE(FollowRestrictiveAdvice(GroundedAdvice(m, "florp"), Eigen::Vector3d(0.1, 0.0762, 0.1)).understood);
  // Off the board: first onto it.
  const FollowResult off =
      FollowRestrictiveAdvice(GroundedAdvice(m, "The target is in the upper right."), Eigen::Vector3d(1.5, 0.0762, 0.6), margin);
  EXPECT_TRUE(RegionOf(RegionName::kUpperRight).Contains(off.point)) << off.point.transpose();
  EXPECT_TRUE(off.moved);
}

TEST(Grounding, FollowingKeepsTheMarginFromTheRegionsBordersWithTheBoard) {
  // The default margin (0.32 m) keeps a followed point that far from the region's borders with
  // the rest of the board, not from the board's edge. Tolerance: the small test model's fuzzy
  // boundary and confidence band (~0.1 m) plus a grid step.
  const GroundingModel& m = FollowGrounding();
  const double tol = 0.1 + kFollowGridStep;
  const GroundedAdvice advice(m, "The target is in the upper right.");  // x > 0, z > 0
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(-0.5, 0.0762, -0.5), Eigen::Vector3d(0.1, 0.0762, 0.6),
                                  Eigen::Vector3d(0.6, 0.0762, -0.7), Eigen::Vector3d(0.0, 0.0762, 0.0)}) {
    const FollowResult f = FollowRestrictiveAdvice(advice, p);
    ASSERT_TRUE(f.understood) << f.reason;
    EXPECT_TRUE(f.moved) << p.transpose();
    EXPECT_GT(f.point.x(), kFollowMargin - tol) << p.transpose() << " -> " << f.point.transpose();
    EXPECT_GT(f.point.z(), kFollowMargin - tol) << p.transpose() << " -> " << f.point.transpose();
    EXPECT_LE(f.point.x(), kBoardHalf);
    EXPECT_LE(f.point.z(), kBoardHalf);
  }
  // Near the board's corner is well inside: kept.
  const Eigen::Vector3d corner(0.75, 0.0762, 0.7);
  const FollowResult kept = FollowRestrictiveAdvice(advice, corner);
  ASSERT_TRUE(kept.understood);
  EXPECT_FALSE(kept.moved);
  EXPECT_EQ(kept.point, corner);
}

TEST(AdviceLanguage, CorrectiveAndRestrictiveAdviceAreToldApart) {
  for (const char* c : {"Move it down.", "move down", "Further left.", "Go up.", "Right.", "Shift it down.",
                        "Push it left a bit.", "move it to the right"})
    EXPECT_TRUE(IsCorrectiveAdvice(c)) << c;
  for (const char* r : {"The target is in the lower left.", "In the top right.", "The left half.", "Check the upper left area.",
                        "The block's region is the bottom right.", "retry", "go", "Move the red block onto the stack"})
    EXPECT_FALSE(IsCorrectiveAdvice(r)) << r;
  // Every template sentence of either kind is classified as its kind.
  for (const auto set : {SentenceSet::kTrain, SentenceSet::kTest}) {
    for (const auto& c : AllCorrectiveSentences(set)) EXPECT_TRUE(IsCorrectiveAdvice(c)) << c;
    for (const auto& r : AllRestrictiveSentences(set)) EXPECT_FALSE(IsCorrectiveAdvice(r)) << r;
  }
}

TEST(AdviceLanguage, NegationsAndTwoRegionsAreRefusedNotMisread) {
  for (const char* bad : {"not in the upper left", "The target isn't in the lower right.", "Anywhere except the left half.",
                          "Outside the top right.", "the upper left and the lower right", "Move it left and up."})
    EXPECT_TRUE(RefusedAdvice(bad).has_value()) << bad;
  EXPECT_NE(RefusedAdvice("the upper left and the lower right")->find("upper left"), std::string::npos);
  EXPECT_FALSE(RefusedAdvice("The target is in the upper left or the lower right.")) << "a choice (M8)";
  for (const auto set : {SentenceSet::kTrain, SentenceSet::kTest}) {
    for (const auto& r : AllRestrictiveSentences(set)) EXPECT_FALSE(RefusedAdvice(r)) << r;
    for (const auto& c : AllCorrectiveSentences(set)) EXPECT_FALSE(RefusedAdvice(c)) << c;
    Rng rng(4);
    for (int k = 0; k < 20; ++k) {
      const std::string sq = CentredSentence({rng.Below(81) - 40, rng.Below(81) - 40}, Quantity::kTarget, set, &rng);
      EXPECT_FALSE(RefusedAdvice(sq)) << sq;
    }
  }
  // Hyphens join words in advice; before a digit they are a minus sign.
  EXPECT_EQ(TokenizeAdvice("lower-left"), (std::vector<std::string>{"lower", "left"}));
  EXPECT_EQ(TokenizeAdvice("z -41"), (std::vector<std::string>{"z", "-", "41"}));
  EXPECT_EQ(Tokenize("lower-left").size(), 3u) << "instructions keep their hyphens (the models' vocabularies do)";
  const GroundedAdvice refused(SmallGrounding(), "not in the upper left");
  EXPECT_FALSE(refused.understood());
  EXPECT_NE(refused.reason().find("negates"), std::string::npos) << refused.reason();
  const GroundedAdvice hyphen(SmallGrounding(), "The target is in the lower-left.");
  EXPECT_TRUE(hyphen.understood()) << hyphen.reason();
  EXPECT_EQ(hyphen.reason().find("unknown"), std::string::npos) << hyphen.reason();
}

TEST(AdviceModel, QuadrantsAreRankedByTheBlockSoftmaxMassOfEachBlocksVote) {
  World w;
  w.num_blocks = 3;
  w.xyz.leftCols(3) << -0.5, 0.5, 0.5,  //
      0.0762, 0.0762, 0.0762,           //
      0.5, 0.5, -0.5;
  BaselinePredictor::Breakdown b;
  b.block_probs = Eigen::VectorXd::Zero(20);
  b.block_probs.head(3) << 0.2, 0.5, 0.3;
  b.offset.setZero();
  auto r = RankQuadrants(w, b);
  ASSERT_EQ(r.size(), 4u);
  EXPECT_EQ(r[0].first, RegionName::kUpperRight);
  EXPECT_DOUBLE_EQ(r[0].second, 0.5);
  EXPECT_EQ(r[1].first, RegionName::kLowerRight);
  EXPECT_EQ(r[2].first, RegionName::kUpperLeft);
  EXPECT_EQ(r[3].second, 0.0);
  // An offset of one metre to the left moves every vote into the left half.
  b.offset << -1.0, 0, 0;
  r = RankQuadrants(w, b);
  EXPECT_EQ(r[0].first, RegionName::kUpperLeft);
  EXPECT_DOUBLE_EQ(r[0].second, 0.7);
  EXPECT_EQ(r[1].first, RegionName::kLowerLeft);
  // A mixture's breakdown carries each block's own proposal: those votes are counted, not
  // block + offset (block 0's proposal is in the lower right, 1's in the lower left).
  b.block_probs.head(3) << 0.3, 0.4, 0.3;
  b.proposals = w.xyz.leftCols(3);
  b.proposals.col(0) << 0.4, 0.0762, -0.3;
  b.proposals.col(1) << -0.2, 0.0762, -0.6;
  const auto mass = QuadrantMass(w, b);
  EXPECT_DOUBLE_EQ(mass[static_cast<size_t>(QuadrantIndex(RegionName::kLowerRight))], 0.3 + 0.3);
  EXPECT_DOUBLE_EQ(mass[static_cast<size_t>(QuadrantIndex(RegionName::kLowerLeft))], 0.4);
  EXPECT_DOUBLE_EQ(mass[static_cast<size_t>(QuadrantIndex(RegionName::kUpperLeft))], 0.0);
  r = RankQuadrants(w, b);
  EXPECT_EQ(r[0].first, RegionName::kLowerRight);
  EXPECT_EQ(r[1].first, RegionName::kLowerLeft);
}

TEST(AdviceModel, FollowingByConditioningKeepsTheNetworksBeliefInsideTheRegion) {
  World w;
  w.num_blocks = 3;
  w.xyz.leftCols(3) << 0.3, 0.5, -0.4,  //
      0.0762, 0.0762, 0.0762,           //
      0.3, 0.5, -0.4;
  BaselinePredictor::Breakdown b;
  b.block_probs = Eigen::VectorXd::Zero(20);
  b.block_probs.head(3) << 0.15, 0.05, 0.8;  // the network believes in the lower-left block
  b.offset.setZero();
  b.prediction = w.xyz.leftCols(3) * b.block_probs.head(3);
  const FollowResult f =
      FollowByConditioning(GroundedAdvice(FollowGrounding(), "The target is in the upper right."), w, b, kBlockInsideMargin);
  ASSERT_TRUE(f.understood) << f.reason;
  // Renormalised over the two upper-right votes: (0.15 * 0.3 + 0.05 * 0.5) / 0.2 = 0.35 in x and z,
  // inside with the margin, so kept there. (With the default margin, 0.32 m, this fuzzy test model
  // moves it further in, to 0.4.)
  EXPECT_NEAR(f.point.x(), 0.35, 1e-6);
  EXPECT_NEAR(f.point.z(), 0.35, 1e-6);
  EXPECT_TRUE(f.moved);
  EXPECT_TRUE(RegionOf(RegionName::kUpperRight).Contains(f.point));
}

TEST(AdviceModel, M5TrainingLeavesTheFrozenGroundingUnchanged) {
  const GroundingModel& g = SmallGrounding();
  const uint32_t before = GroundingFingerprint(g);
  const AdviceSetup setup(AdviceProtocol::kM5, &g);
  const Split train = LoadSplit(blocks::testing::DataDir(), "train");
  TrainConfig c;
  c.epochs = 2;
  c.model.embed = 8;
  c.model.hidden = 8;
  c.max_train_moves = 4;
  c.advice = &setup;
  BaselineModel m;
  const auto losses = TrainBaselineInMemory(c, Quantity::kTarget, train, &m);
  EXPECT_EQ(m.config.advice_dim, g.config.fc);
  EXPECT_EQ(m.advice, AdviceProtocol::kM5);
  EXPECT_EQ(m.grounding_fingerprint, before);
  EXPECT_EQ(GroundingFingerprint(g), before) << "the grounding model must stay frozen";
  EXPECT_NE(m.params.advice.w.norm(), 0.0f);
  // Advice changes the prediction (the advice path is wired in).
  const BaselinePredictor pred(m);
  std::vector<const Example*> exs = {&train.examples[0]};
  const Eigen::Matrix3Xd plain = pred.Predict(exs);
  const Eigen::Matrix3Xd advised = pred.Predict(exs, [&](BaselineBatch<float>* b, size_t) {
    setup.AddSentences(m.vocabulary, {"The target is in the lower left."}, b);
  });
  EXPECT_GT((plain - advised).norm(), 0.0);
  // Grounded advice enters exactly as the tabulated template sentence does.
  const GroundedAdvice read(g, "The target is in the lower left.");
  const Eigen::Matrix3Xd grounded = pred.Predict(exs, [&](BaselineBatch<float>* b, size_t) { setup.AddAdvice({&read}, b); });
  EXPECT_EQ(grounded, advised);
}

TEST(AdviceModel, M4AppendsAdviceTokensAfterTheSeparator) {
  const AdviceSetup setup(AdviceProtocol::kM4, nullptr);
  const Vocabulary v = Vocabulary::Build({Tokenize("move the block"), Tokenize("|"), Tokenize("In the lower left.")}, 1);
  BaselineBatch<float> b;
  b.tokens = {{v.Id("move")}};
  setup.AddSentences(v, {"In the lower left."}, &b);
  ASSERT_EQ(b.tokens[0].size(), 7u);
  EXPECT_EQ(b.tokens[0][1], v.Id("|"));
  EXPECT_EQ(b.tokens[0][4], v.Id("lower"));
  EXPECT_THROW(AdviceSetup(AdviceProtocol::kM5, nullptr), std::invalid_argument);
}

}  // namespace test_advice
}  // namespace blocks::learn
