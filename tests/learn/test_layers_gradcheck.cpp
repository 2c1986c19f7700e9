// Every layer's backward pass against central finite differences (see gradcheck.h).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <utility>
#include <vector>

#include "blocks/learn/layers.h"
#include "blocks/learn/optim.h"
#include "gradcheck.h"

namespace blocks::learn {
namespace test_layers_gradcheck {

using testing::ExpectGradientsMatch;
using testing::RandomMat;

double Dot(const MatD& a, const MatD& b) { return (a.array() * b.array()).sum(); }

TEST(LinearGrad, MatchesFiniteDifferences) {
  Rng rng(1);
  LinearParams<double> p, g;
  p.Resize(5, 4);
  p.InitUniform(&rng);
  g.Resize(5, 4);
  MatD x = RandomMat(5, 3, &rng);
  const MatD up = RandomMat(4, 3, &rng);
  MatD y;
  LinearForward(p, x, &y);
  MatD dx = MatD::Zero(5, 3);
  LinearBackward(p, x, up, &g, &dx);
  TensorList<double> params, grads;
  p.Append("lin", &params);
  g.Append("lin", &grads);
  MatD gx = dx;
  params.push_back({"x", &x});
  grads.push_back({"dx", &gx});
  ExpectGradientsMatch(params, grads, [&] {
    MatD yy;
    LinearForward(p, x, &yy);
    return Dot(yy, up);
  });
}

TEST(LinearGrad, BackwardAccumulates) {
  Rng rng(2);
  LinearParams<double> p, g;
  p.Resize(3, 2);
  p.InitUniform(&rng);
  g.Resize(3, 2);
  const MatD x = RandomMat(3, 4, &rng), up = RandomMat(2, 4, &rng);
  LinearBackward(p, x, up, &g, static_cast<MatD*>(nullptr));
  const MatD once = g.w;
  LinearBackward(p, x, up, &g, static_cast<MatD*>(nullptr));
  EXPECT_TRUE(g.w.isApprox(2 * once, 1e-12));
}

TEST(EmbeddingGrad, MatchesFiniteDifferencesWithRepeatedIds) {
  Rng rng(3);
  EmbeddingParams<double> p, g;
  p.Resize(6, 4);
  FillUniform(&p.table, -1, 1, &rng);
  g.Resize(6, 4);
  const std::vector<int> ids = {1, 3, 1, 5, 0, 1};
  const MatD up = RandomMat(4, static_cast<int>(ids.size()), &rng);
  EmbeddingBackward(ids, up, &g);
  TensorList<double> params, grads;
  p.Append("emb", &params);
  g.Append("emb", &grads);
  ExpectGradientsMatch(params, grads, [&] {
    MatD out;
    EmbeddingForward(p, ids, &out);
    return Dot(out, up);
  });
}

// Packed sequences of unequal lengths, upstream gradient on every hidden output.
void CheckLstm(const std::vector<int>& lengths, uint64_t seed) {
  Rng rng(seed);
  const int in = 3, hidden = 4;
  const PackedLayout layout = PackedLayout::FromSortedLengths(lengths);
  LstmParams<double> p, g;
  p.Resize(in, hidden);
  p.InitUniform(&rng);
  p.wx *= 2.0;  // larger weights exercise the non-linear regime of the gates
  p.wh *= 2.0;
  g.Resize(in, hidden);
  MatD x = RandomMat(in, layout.total, &rng);
  const MatD up = RandomMat(hidden, layout.total, &rng);
  LstmCache<double> cache;
  LstmForward(p, x, layout, &cache);
  MatD dx = MatD::Zero(in, layout.total);
  LstmBackward(p, x, cache, up, &g, &dx);
  TensorList<double> params, grads;
  p.Append("lstm", &params);
  g.Append("lstm", &grads);
  params.push_back({"x", &x});
  grads.push_back({"dx", &dx});
  ExpectGradientsMatch(params, grads, [&] {
    LstmCache<double> c;
    LstmForward(p, x, layout, &c);
    return Dot(c.h, up);
  });
}

TEST(LstmGrad, EqualLengths) { CheckLstm({4, 4}, 4); }
TEST(LstmGrad, UnequalLengthsPacked) { CheckLstm({5, 3, 3, 1}, 5); }
TEST(LstmGrad, SingleStep) { CheckLstm({1}, 6); }

TEST(PackedLayout, OffsetsAndBatchSizes) {
  const PackedLayout l = PackedLayout::FromSortedLengths({3, 2, 2, 1});
  EXPECT_EQ(l.batch_sizes, (std::vector<int>{4, 3, 1}));
  EXPECT_EQ(l.offsets, (std::vector<int>{0, 4, 7}));
  EXPECT_EQ(l.total, 8);
  EXPECT_THROW(PackedLayout::FromSortedLengths({1, 2}), std::logic_error);
}

TEST(SoftmaxGrad, MatchesFiniteDifferencesWithMask) {
  Rng rng(6);
  MatD logits = RandomMat(5, 3, &rng, 3.0);
  MatD mask = MatD::Ones(5, 3);
  mask(4, 0) = 0;
  mask(1, 2) = 0;
  const MatD up = RandomMat(5, 3, &rng);
  MatD probs;
  SoftmaxForward(logits, &mask, &probs);
  EXPECT_EQ(probs(4, 0), 0.0);
  EXPECT_NEAR(probs.col(0).sum(), 1.0, 1e-12);
  MatD dl = MatD::Zero(5, 3);
  SoftmaxBackward(probs, up, &dl);
  TensorList<double> params = {{"logits", &logits}}, grads = {{"dlogits", &dl}};
  ExpectGradientsMatch(params, grads, [&] {
    MatD pp;
    SoftmaxForward(logits, &mask, &pp);
    return Dot(pp, up);
  });
}

TEST(DropoutGrad, MatchesFiniteDifferencesAndScales) {
  Rng rng(7);
  const MatD mask = SampleDropoutMask<double>(6, 4, 0.5, &rng);
  for (Eigen::Index i = 0; i < mask.size(); ++i) EXPECT_TRUE(mask.data()[i] == 0.0 || mask.data()[i] == 2.0);
  EXPECT_GT(mask.sum(), 0.0);
  MatD x = RandomMat(6, 4, &rng);
  const MatD up = RandomMat(6, 4, &rng);
  MatD dx = MatD::Zero(6, 4);
  DropoutBackward(mask, up, &dx);
  TensorList<double> params = {{"x", &x}}, grads = {{"dx", &dx}};
  ExpectGradientsMatch(params, grads, [&] {
    MatD y;
    DropoutForward(x, mask, &y);
    return Dot(y, up);
  });
}

class LeakyReluGrad : public ::testing::TestWithParam<double> {};
TEST_P(LeakyReluGrad, MatchesFiniteDifferences) {
  Rng rng(8);
  MatD x = RandomMat(5, 4, &rng);
  // Keep entries away from the kink at 0, where the derivative is undefined.
  x = x.unaryExpr([](double v) { return v >= 0 ? v + 0.1 : v - 0.1; });
  const MatD up = RandomMat(5, 4, &rng);
  MatD dx = MatD::Zero(5, 4);
  LeakyReluBackward(x, up, GetParam(), &dx);
  TensorList<double> params = {{"x", &x}}, grads = {{"dx", &dx}};
  ExpectGradientsMatch(params, grads, [&] {
    MatD y;
    LeakyReluForward(x, GetParam(), &y);
    return Dot(y, up);
  });
}
INSTANTIATE_TEST_SUITE_P(ReluAndLeaky, LeakyReluGrad, ::testing::Values(0.0, 0.01, 0.2));

TEST(Adam, OneStepMatchesTheFormula) {
  MatF p(1, 2), g(1, 2);
  p << 1.0f, -2.0f;
  g << 0.5f, -0.25f;
  TensorList<float> params = {{"p", &p}}, grads = {{"g", &g}};
  AdamState state;
  state.Init(params);
  AdamConfig cfg;
  AdamStep(cfg, params, grads, &state);
  // After one step with bias correction, the update is lr * g / (|g| + eps) ~ lr * sign(g).
  EXPECT_NEAR(p(0, 0), 1.0 - 0.001, 1e-6);
  EXPECT_NEAR(p(0, 1), -2.0 + 0.001, 1e-6);
  EXPECT_EQ(state.step, 1);
}

TEST(ClipGlobalNorm, ScalesToTheLimitOnlyWhenAbove) {
  MatF a(1, 2), b(1, 1);
  a << 3.0f, 0.0f;
  b << 4.0f;
  TensorList<float> grads = {{"a", &a}, {"b", &b}};
  EXPECT_NEAR(ClipGlobalNorm(grads, 10.0), 5.0, 1e-6);
  EXPECT_FLOAT_EQ(b(0, 0), 4.0f);
  EXPECT_NEAR(ClipGlobalNorm(grads, 1.0), 5.0, 1e-6);
  EXPECT_NEAR(std::sqrt(a.squaredNorm() + b.squaredNorm()), 1.0, 1e-5);
}

// The fast clip against the plain one, bit for bit: random gradient sets of the models' sizes
// with limits far below and above their norm, at it, just under it, and where the scale's double
// lands within a few ulps of halfway between two floats (the cases only the reference's own sum
// can settle; there the fast path must fall back to it).
TEST(ClipGlobalNorm, LeavesEveryBitAsTheReferenceDoes) {
  Rng rng(7);
  int fallbacks = 0, fast = 0, near_half = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const std::vector<std::pair<int, int>> shapes = {{1, 1}, {7, 3}, {256, 512}, {1024, 257}, {13, 1}};
    std::vector<MatF> base;
    for (const auto& [r, c] : shapes) {
      MatF m(r, c);
      const float spread = std::pow(10.0f, static_cast<float>(rng.Uniform(-3, 1)));
      for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = static_cast<float>(rng.Uniform(-1, 1)) * spread;
      base.push_back(m);
    }
    std::vector<MatF> probe = base;
    TensorList<float> probe_list;
    for (size_t i = 0; i < probe.size(); ++i) probe_list.push_back({"g" + std::to_string(i), &probe[i]});
    const double norm = ClipGlobalNormReference(probe_list, std::numeric_limits<double>::infinity());
    // The limit that puts the scale max/(norm + 1e-12) at a float's halfway point, nudged by a few ulps.
    const float below = static_cast<float>(rng.Uniform(0.05, 0.95));
    const double half = 0.5 * (static_cast<double>(below) + static_cast<double>(std::nextafter(below, 1.0f)));
    const double at_half = half * (norm + 1e-12) * (1.0 + static_cast<double>(trial % 7 - 3) * 0x1p-52);
    for (const double limit : {norm * 1e-3, norm * 0.5, at_half, std::nextafter(norm, 0.0), norm, norm * 2.0, 1e30}) {
      std::vector<MatF> a = base, b = base;
      TensorList<float> la, lb;
      for (size_t i = 0; i < a.size(); ++i) {
        la.push_back({"g", &a[i]});
        lb.push_back({"g", &b[i]});
      }
      bool exact = false;
      const double got = ClipGlobalNorm(la, limit, &exact);
      const double want = ClipGlobalNormReference(lb, limit);
      (exact ? fallbacks : fast) += 1;
      if (limit == at_half) near_half += exact;
      EXPECT_NEAR(got, want, 1e-9 * want);
      if (exact) {
        EXPECT_EQ(got, want);
      }
      for (size_t i = 0; i < a.size(); ++i)
        ASSERT_EQ(std::memcmp(a[i].data(), b[i].data(), sizeof(float) * static_cast<size_t>(a[i].size())), 0)
            << "trial " << trial << ", limit " << limit << " (norm " << norm << "), tensor " << i << (exact ? ", exact sum" : ", fast sum");
    }
  }
  // Both paths ran: the limits away from the norm settle fast, the ones at the norm and at a
  // halfway point need the reference's sum.
  EXPECT_GE(fast, 60 * 4);
  EXPECT_GE(fallbacks, 60);
  EXPECT_GE(near_half, 30);
}

TEST(ClipGlobalNorm, ANonFiniteGradientLeavesThemAsTheReferenceDoes) {
  MatF a(2, 2), b(2, 2);
  a << 1.0f, std::numeric_limits<float>::quiet_NaN(), 3.0f, 4.0f;
  b = a;
  TensorList<float> la = {{"a", &a}}, lb = {{"b", &b}};
  bool exact = false;
  EXPECT_TRUE(std::isnan(ClipGlobalNorm(la, 1.0, &exact)));
  EXPECT_TRUE(exact);
  EXPECT_TRUE(std::isnan(ClipGlobalNormReference(lb, 1.0)));
  EXPECT_EQ(std::memcmp(a.data(), b.data(), sizeof(float) * 4), 0);
}

}  // namespace test_layers_gradcheck
}  // namespace blocks::learn
