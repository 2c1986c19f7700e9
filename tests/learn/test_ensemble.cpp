// Ensembles of reference-mixture models: the geometric median against a plain minimisation, the
// pooled breakdown, and what an ensemble refuses.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "blocks/learn/baseline.h"
#include "blocks/learn/data.h"

namespace blocks::learn {
namespace test_ensemble {

double Cost(const Eigen::Matrix3Xd& p, const Eigen::VectorXd& w, const Eigen::Vector3d& x) {
  double c = 0;
  for (Eigen::Index i = 0; i < p.cols(); ++i) c += w(i) * (p.col(i) - x).norm();
  return c;
}

// The plain reference: pattern search on the cost from the weighted mean, halving the step.
Eigen::Vector3d PlainMinimum(const Eigen::Matrix3Xd& p, const Eigen::VectorXd& w) {
  Eigen::Vector3d x = p * w / w.sum();
  for (double step = 1.0; step > 1e-11; step *= 0.5) {
    bool moved = true;
    while (moved) {
      moved = false;
      for (int axis = 0; axis < 3; ++axis)
        for (const double sign : {-1.0, 1.0}) {
          Eigen::Vector3d y = x;
          y(axis) += sign * step;
          if (Cost(p, w, y) < Cost(p, w, x)) {
            x = y;
            moved = true;
          }
        }
    }
  }
  return x;
}

TEST(GeometricMedian, MatchesAPlainMinimisationOnRandomPointSets) {
  Rng rng(5);
  auto u = [&] { return rng.Uniform(-1, 1); };
  auto pos = [&] { return rng.Uniform(0.01, 1); };
  int on_a_point = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const int n = 2 + trial % 9;
    Eigen::Matrix3Xd p(3, n);
    Eigen::VectorXd w(n);
    for (int i = 0; i < n; ++i) {
      p.col(i) << u(), u(), u();
      w(i) = pos();
    }
    if (trial % 4 == 0) w(0) = w.sum();  // more than half of the weight: the median is that point
    const Eigen::Vector3d x = GeometricMedian(p, w);
    const Eigen::Vector3d ref = PlainMinimum(p, w);
    EXPECT_LE(Cost(p, w, x), Cost(p, w, ref) + 1e-9) << "trial " << trial;
    EXPECT_LT((x - ref).norm(), 1e-4) << "trial " << trial;
    for (int i = 0; i < n; ++i) on_a_point += (x - p.col(i)).norm() == 0.0;
    if (trial % 4 == 0) {
      EXPECT_EQ((x - p.col(0)).norm(), 0.0) << "trial " << trial;
    }
  }
  EXPECT_GE(on_a_point, 10);
  EXPECT_LT(on_a_point, 40) << "some medians lie off every point";
}

TEST(GeometricMedian, KnownCasesAndCoincidentPoints) {
  Eigen::Matrix3Xd line(3, 3);
  line << 0, 1, 5, 0, 0, 0, 0, 0, 0;
  EXPECT_EQ(GeometricMedian(line, Eigen::Vector3d(1, 1, 1)), Eigen::Vector3d(1, 0, 0)) << "the middle of three";
  Eigen::Matrix3Xd square(3, 4);
  square << 0, 1, 1, 0, 0, 0, 0, 0, 0, 0, 1, 1;
  EXPECT_LT((GeometricMedian(square, Eigen::Vector4d(1, 1, 1, 1)) - Eigen::Vector3d(0.5, 0, 0.5)).norm(), 1e-9);
  // One block proposed by three members at once outweighs two others: it is one point of their weight.
  Eigen::Matrix3Xd pooled(3, 5);
  pooled << 0, 0, 0, 1, -1, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1;
  EXPECT_EQ(GeometricMedian(pooled, Eigen::VectorXd::Constant(5, 0.2)), Eigen::Vector3d::Zero());
  // A point of zero weight, however far, is not there.
  Eigen::Matrix3Xd far(3, 3);
  far << 0, 1, 1e6, 0, 0, 0, 0, 0, 0;
  EXPECT_EQ(GeometricMedian(far, Eigen::Vector3d(2, 1, 0)), Eigen::Vector3d::Zero());
  EXPECT_EQ(GeometricMedian(far.leftCols(1), Eigen::VectorXd::Ones(1)), Eigen::Vector3d::Zero());
}

TEST(GeometricMedian, BadWeightsAreRefusedByValue) {
  Eigen::Matrix3Xd p = Eigen::Matrix3Xd::Zero(3, 2);
  EXPECT_THROW(GeometricMedian(p, Eigen::VectorXd::Ones(3)), std::invalid_argument);
  EXPECT_THROW(GeometricMedian(p, Eigen::Vector2d(0, 0)), std::invalid_argument);
  EXPECT_THROW(GeometricMedian(p, Eigen::Vector2d(1, -1)), std::invalid_argument);
  EXPECT_THROW(GeometricMedian(p, Eigen::Vector2d(1, std::nan(""))), std::invalid_argument);
  p(0, 1) = std::numeric_limits<double>::infinity();
  try {
    GeometricMedian(p, Eigen::Vector2d(1, 1));
    ADD_FAILURE() << "a non-finite point of positive weight";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("point 1"), std::string::npos) << e.what();
  }
  EXPECT_EQ(GeometricMedian(p, Eigen::Vector2d(1, 0)), Eigen::Vector3d::Zero()) << "of zero weight, it is ignored";
}

BaselineModel TinyAuto(bool source, uint64_t seed, MixtureReadout readout) {
  BaselineModel m;
  m.name = "auto";
  m.config.embed = 4;
  m.config.hidden = 5;
  m.config.slots = 6;
  m.config.directions = 3;
  m.config.board_features = 4;
  MakeAuto(&m.config, source);
  m.config.mixture_sigma = 2.0;
  m.config.readout = readout;
  m.predicts = source ? Quantity::kSource : Quantity::kTarget;
  m.vocabulary = Vocabulary::Build({{"move", "the", "left", "right", "block", "of", "it", "put"}}, 1);
  m.config.vocab = m.vocabulary.size();
  Rng rng(seed);
  m.params.Init(m.config, &rng);
  return m;
}

std::vector<Example> Boards() {
  std::vector<Example> out;
  for (int b = 0; b < 3; ++b) {
    Example ex;
    ex.world.num_blocks = 4 + b;
    for (int k = 0; k < ex.world.num_blocks; ++k) ex.world.xyz.col(k) << 0.27 * k - 0.5 + 0.05 * b, 0.0762, 0.13 * k - 0.2 * b;
    ex.instruction = b == 1 ? "move the left block" : "put the right block left of it";
    out.push_back(ex);
  }
  return out;
}

TEST(Ensemble, PoolsTheMembersMixturesAndReadsTheirMedianOrMean) {
  const std::vector<Example> boards = Boards();
  std::vector<const Example*> examples;
  for (const Example& e : boards) examples.push_back(&e);
  for (const bool source : {true, false}) {
    const BaselineModel a = TinyAuto(source, 11, MixtureReadout::kMean), b = TinyAuto(source, 12, MixtureReadout::kMean),
                        c = TinyAuto(source, 13, MixtureReadout::kMean);
    const BaselinePredictor pa(a), pb(b), pc(c);
    const BaselinePredictor mean({&a, &b, &c}, EnsembleReadout::kMean), median({&a, &b, &c}, EnsembleReadout::kMedian);
    EXPECT_EQ(mean.ensemble_size(), 3u);
    EXPECT_EQ(&mean.model(), &a);
    const auto da = pa.PredictBreakdowns(examples), db = pb.PredictBreakdowns(examples), dc = pc.PredictBreakdowns(examples);
    const auto dm = mean.PredictBreakdowns(examples), dmed = median.PredictBreakdowns(examples);
    const Eigen::Matrix3Xd batch = median.Predict(examples);
    for (size_t i = 0; i < boards.size(); ++i) {
      // The mean readout: the members' mean predictions averaged.
      EXPECT_LT((dm[i].prediction - (da[i].prediction + db[i].prediction + dc[i].prediction) / 3).norm(), 1e-6) << source;
      EXPECT_LT((dm[i].block_probs - (da[i].block_probs + db[i].block_probs + dc[i].block_probs) / 3).norm(), 1e-12);
      // The median readout: the geometric median of all 3 x slots proposals, each of probability / 3.
      const Eigen::Index S = a.config.slots;
      Eigen::Matrix3Xd points(3, 3 * S);
      Eigen::VectorXd weights(3 * S);
      points << da[i].proposals, db[i].proposals, dc[i].proposals;
      weights << da[i].block_probs / 3, db[i].block_probs / 3, dc[i].block_probs / 3;
      EXPECT_LT((dmed[i].prediction - GeometricMedian(points, weights)).norm(), 1e-12);
      EXPECT_LT((batch.col(static_cast<Eigen::Index>(i)) - dmed[i].prediction).norm(), 1e-12);
      EXPECT_GT((dmed[i].prediction - dm[i].prediction).norm(), 1e-6) << "median and mean differ on untrained models";
      // Each block's proposal: the members' proposals of it, averaged by their probabilities.
      const Eigen::Vector3d p0 = (da[i].proposals.col(0) * da[i].block_probs(0) + db[i].proposals.col(0) * db[i].block_probs(0) +
                                  dc[i].proposals.col(0) * dc[i].block_probs(0)) /
                                 (3 * dmed[i].block_probs(0));
      EXPECT_LT((dmed[i].proposals.col(0) - p0).norm(), 1e-9);
      Eigen::Index best = 0;
      dmed[i].block_probs.maxCoeff(&best);
      ASSERT_TRUE(dmed[i].likeliest.has_value());
      EXPECT_LT((*dmed[i].likeliest - dmed[i].proposals.col(best)).norm(), 1e-12);
      if (source) {
        EXPECT_LT((*dmed[i].likeliest - boards[i].world.xyz.col(best)).norm(), 1e-6) << "a source proposal is its block";
      }
      // A padded slot holds no mass.
      EXPECT_EQ(dmed[i].block_probs.tail(S - boards[i].world.num_blocks).sum(), 0.0);
    }
    // One instruction on one board: the batch's answer.
    const auto one = median.PredictBreakdown(boards[1].world, boards[1].instruction);
    EXPECT_LT((one.prediction - dmed[1].prediction).norm(), 1e-5);
    // An ensemble of one model twice is that model's mixture read by its median.
    const BaselinePredictor twice({&a, &a}, EnsembleReadout::kMedian);
    EXPECT_LT((twice.Predict(examples).col(0) - GeometricMedian(da[0].proposals, da[0].block_probs)).norm(), 1e-9);
  }
}

TEST(Ensemble, MembersThatCannotBePooledAreRefusedByName) {
  const BaselineModel a = TinyAuto(true, 1, MixtureReadout::kMean), b = TinyAuto(true, 2, MixtureReadout::kMean);
  const BaselineModel target = TinyAuto(false, 3, MixtureReadout::kMean);
  auto refused = [](const std::vector<const BaselineModel*>& members, const char* says) {
    try {
      BaselinePredictor p(members, EnsembleReadout::kMedian);
      ADD_FAILURE() << "accepted; expected: " << says;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  };
  refused({&a}, "at least 2 members");
  refused({}, "needs members");
  refused({&a, &target}, "member 2 (auto target) predicts another quantity");
  BaselineModel regression = b;
  regression.config.objective = HeadObjective::kRegression;
  refused({&a, &regression}, "pools reference mixtures");
  BaselineModel advised = b;
  advised.advice = AdviceProtocol::kM5;
  refused({&a, &advised}, "takes M5 advice");
  BaselineModel other_words = b;
  other_words.vocabulary = Vocabulary::Build({{"move", "the", "block"}}, 1);
  refused({&a, &other_words}, "another vocabulary");
  BaselineModel reads_moved = TinyAuto(false, 4, MixtureReadout::kMean);
  reads_moved.config.source_feature = true;
  refused({&target, &reads_moved}, "reads the moved block");
  BaselineModel mirrored = b;
  mirrored.config.mirror_average = true;
  refused({&a, &mirrored}, "averages itself with its mirror image");
  EXPECT_THROW(ParseEnsembleReadout("mode"), std::invalid_argument);
  EXPECT_EQ(ParseEnsembleReadout("median"), EnsembleReadout::kMedian);
}

}  // namespace test_ensemble
}  // namespace blocks::learn
