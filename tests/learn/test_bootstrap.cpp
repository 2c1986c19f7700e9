// The clustered bootstrap: its intervals' coverage on synthetic clustered data of known mean, the
// same figures as a resample built by hand, paired differences, and refused input.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <string>

#include "data_dir.h"
#include "blocks/learn/bootstrap.h"
#include "blocks/learn/tensor.h"

namespace blocks::learn {
namespace test_bootstrap {

// 80 moves of 9 instructions, as the test split: value = mean + move effect + noise, both normal
// with sd 1 (intra-cluster correlation 0.5, so the unclustered bootstrap's variance is too small by
// the design effect 1 + 8 * 0.5 = 5).
constexpr int kMoves = 80, kPerMove = 9;
constexpr double kTrueMean = 3.0;

std::vector<double> ClusteredSample(Rng* rng) {
  std::vector<double> v;
  for (int k = 0; k < kMoves; ++k) {
    const double effect = rng->Normal();
    for (int i = 0; i < kPerMove; ++i) v.push_back(kTrueMean + effect + rng->Normal());
  }
  return v;
}

Clusters Moves() {
  Clusters c;
  for (int k = 0; k < kMoves; ++k) c.emplace_back(k * kPerMove, (k + 1) * kPerMove);
  return c;
}

bool Covers(const Interval& i, double x) { return i.lo <= x && x <= i.hi; }

// Coverage over 2,000 data sets, not 400: a coverage measured over 400 has a binomial sd of 1.1
// points, too wide for a 93-97% band around the percentile bootstrap's true coverage here (about
// 94.2%: with 80 clusters it runs a little below nominal, z against t(79) and the (K-1)/K of the
// bootstrap variance). The first 400 data sets of this stream give 91.0%, and the exact t interval
// on the move means covers only 92.25% of them too: bad luck of those 400, not of the method. Over
// 2,000 the sd is 0.5 points. The clustered bootstrap runs with the default 2,000 draws; the
// unclustered one, which only has to fall short, on the first 400 data sets with 1,000 draws
// (it draws 720 units instead of 80; this keeps the test at a few seconds).
TEST(Bootstrap, ClusteredIntervalsCoverTheMeanAndUnclusteredOnesDoNot) {
  constexpr int kDataSets = 2000, kUnclusteredDataSets = 400;
  int clustered = 0, clustered_median = 0, unclustered = 0;
  const Clusters moves = Moves(), singles = SingletonClusters(kMoves * kPerMove);
  for (int d = 0; d < kDataSets; ++d) {
    Rng rng(MixSeed({2019, static_cast<uint64_t>(d)}));
    const std::vector<double> v = ClusteredSample(&rng);
    BootstrapOptions o;
    o.seed = static_cast<uint64_t>(d) + 1;
    const ErrorEstimate c = BootstrapErrors(v, moves, o);
    clustered += Covers(c.mean_ci, kTrueMean);
    clustered_median += Covers(c.median_ci, kTrueMean);  // (normal: the population median is the mean)
    if (d >= kUnclusteredDataSets) continue;
    o.draws = 1000;
    unclustered += Covers(BootstrapErrors(v, singles, o).mean_ci, kTrueMean);
  }
  const double rate = 100.0 * clustered / kDataSets, rate_median = 100.0 * clustered_median / kDataSets,
               rate_unclustered = 100.0 * unclustered / kUnclusteredDataSets;
  std::printf("coverage of the true mean: clustered %.2f%% (median %.2f%%) over %d data sets, unclustered %.2f%% over %d\n",
              rate, rate_median, kDataSets, rate_unclustered, kUnclusteredDataSets);
  EXPECT_GE(rate, 93.0);
  EXPECT_LE(rate, 97.0);
  EXPECT_GE(rate_median, 92.0);
  EXPECT_LE(rate_median, 98.0);
  EXPECT_LT(rate_unclustered, 80.0) << "resampling single instructions ignores their moves' shared error";
}

// The header's procedure spelled out: expand the drawn clusters, learn::Summarize, type-7 quantiles.
Interval ByHand(const std::vector<std::vector<double>>& by_seed, const Clusters& clusters, const BootstrapOptions& o,
                bool median) {
  Rng rng(o.seed);
  const int k = static_cast<int>(clusters.size());
  std::vector<double> stats;
  for (int b = 0; b < o.draws; ++b) {
    std::vector<int> picked;
    for (int j = 0; j < k; ++j) picked.push_back(rng.Below(k));
    double stat = 0;
    for (const auto& v : by_seed) {
      std::vector<double> resample;
      for (int c : picked)
        for (int i = clusters[static_cast<size_t>(c)].first; i < clusters[static_cast<size_t>(c)].second; ++i)
          resample.push_back(v[static_cast<size_t>(i)]);
      const ErrorSummary s = Summarize(resample);
      stat += median ? s.median : s.mean;
    }
    stats.push_back(stat / static_cast<double>(by_seed.size()));
  }
  std::sort(stats.begin(), stats.end());
  auto q = [&](double p) {
    const double h = (static_cast<double>(stats.size()) - 1) * p;
    const auto i = static_cast<size_t>(std::floor(h));
    return i + 1 >= stats.size() ? stats.back() : stats[i] + (h - static_cast<double>(i)) * (stats[i + 1] - stats[i]);
  };
  return {q((1 - o.level) / 2), q((1 + o.level) / 2)};
}

TEST(Bootstrap, MatchesAResampleBuiltByHand) {
  // Clusters of unequal sizes (the resample's size varies, odd and even), with tied values.
  const Clusters clusters = {{0, 1}, {1, 4}, {4, 6}, {6, 10}, {10, 11}, {11, 13}, {13, 16}};
  Rng rng(7);
  std::vector<std::vector<double>> by_seed(2);
  for (auto& v : by_seed)
    for (int i = 0; i < 16; ++i) v.push_back(std::round(rng.Uniform(0, 6) * 2) / 2);
  BootstrapOptions o;
  o.draws = 300;
  o.seed = 11;
  o.level = 0.9;
  for (const auto& seeds : {std::vector<std::vector<double>>{by_seed[0]}, by_seed}) {
    const ErrorEstimate e = BootstrapErrors(seeds, clusters, o);
    const Interval med = ByHand(seeds, clusters, o, true), mean = ByHand(seeds, clusters, o, false);
    EXPECT_NEAR(e.median_ci.lo, med.lo, 1e-12) << seeds.size() << " seed(s)";
    EXPECT_NEAR(e.median_ci.hi, med.hi, 1e-12);
    EXPECT_NEAR(e.mean_ci.lo, mean.lo, 1e-12);
    EXPECT_NEAR(e.mean_ci.hi, mean.hi, 1e-12);
    EXPECT_LT(e.mean_ci.lo, e.mean_ci.hi);
  }
}

TEST(Bootstrap, ThePointIsSummarizeAveragedOverSeedsAndTheDrawIsReproducible) {
  Rng rng(3);
  const std::vector<double> a = ClusteredSample(&rng), b = ClusteredSample(&rng);
  const ErrorEstimate one = BootstrapErrors(a, Moves());
  EXPECT_EQ(one.point.median, Summarize(a).median);  // exactly: the rows' figures do not move
  EXPECT_EQ(one.point.mean, Summarize(a).mean);
  EXPECT_EQ(one.point.n, 720);
  const ErrorEstimate two = BootstrapErrors({a, b}, Moves());
  EXPECT_EQ(two.point.median, (Summarize(a).median + Summarize(b).median) / 2);
  EXPECT_EQ(two.point.mean, (Summarize(a).mean + Summarize(b).mean) / 2);
  const ErrorEstimate again = BootstrapErrors(a, Moves());
  EXPECT_EQ(again.median_ci.lo, one.median_ci.lo);
  EXPECT_EQ(again.mean_ci.hi, one.mean_ci.hi);
  BootstrapOptions other;
  other.seed = 2;
  EXPECT_NE(BootstrapErrors(a, Moves(), other).mean_ci.lo, one.mean_ci.lo);
  EXPECT_LE(one.median_ci.lo, one.point.median);
  EXPECT_LE(one.point.median, one.median_ci.hi);
  EXPECT_LE(one.mean_ci.lo, one.point.mean);
  EXPECT_LE(one.point.mean, one.mean_ci.hi);
}

TEST(BootstrapDifference, IdenticalInputsDifferByZeroWithPOne) {
  Rng rng(5);
  const std::vector<double> a = ClusteredSample(&rng);
  const Difference d = BootstrapDifference({a}, {a}, Moves());
  EXPECT_EQ(d.median, 0);
  EXPECT_EQ(d.mean, 0);
  EXPECT_EQ(d.median_ci.lo, 0);
  EXPECT_EQ(d.median_ci.hi, 0);
  EXPECT_EQ(d.mean_ci.lo, 0);
  EXPECT_EQ(d.mean_ci.hi, 0);
  EXPECT_EQ(d.median_p, 1);
  EXPECT_EQ(d.mean_p, 1);
  EXPECT_FALSE(ExcludesZero(d.mean_ci));
}

TEST(BootstrapDifference, AClearShiftExcludesZeroAndTwoSeedsOfOneModelDoNot) {
  Rng rng(6);
  const std::vector<double> a = ClusteredSample(&rng);
  // B: A's moves, 0.5 worse, with its own instruction noise (sd 0.3): their shared move effects cancel.
  std::vector<double> b = a, c = a;
  for (double& x : b) x += 0.5 + 0.3 * rng.Normal();
  for (double& x : c) x += 0.3 * rng.Normal();  // another "seed": no shift
  const Difference d = BootstrapDifference({a}, {b}, Moves());
  EXPECT_NEAR(d.mean, -0.5, 0.05);
  EXPECT_LT(d.mean_ci.hi, 0);
  EXPECT_LT(d.median_ci.hi, 0);
  EXPECT_TRUE(ExcludesZero(d.mean_ci));
  EXPECT_DOUBLE_EQ(d.mean_p, 2.0 / 2001) << "every draw on one side: the smallest p";
  EXPECT_LT(d.median_p, 0.01);
  EXPECT_LE(d.mean_ci.lo, d.mean);
  EXPECT_LE(d.mean, d.mean_ci.hi);
  // Pairing: A's own interval is wide (its moves vary), the paired difference's is narrow.
  const ErrorEstimate ea = BootstrapErrors(a, Moves());
  EXPECT_LT(d.mean_ci.hi - d.mean_ci.lo, 0.25 * (ea.mean_ci.hi - ea.mean_ci.lo));
  const Difference same = BootstrapDifference({a}, {c}, Moves());
  EXPECT_FALSE(ExcludesZero(same.mean_ci)) << same.mean_ci.lo << " " << same.mean_ci.hi;
  EXPECT_GT(same.mean_p, 0.05);
  // Several seeds per side: averaged within each draw.
  const Difference seeds = BootstrapDifference({a, c}, {b}, Moves());
  EXPECT_NEAR(seeds.mean, (Summarize(a).mean + Summarize(c).mean) / 2 - Summarize(b).mean, 1e-12);
  EXPECT_TRUE(ExcludesZero(seeds.mean_ci));
}

void ExpectRefused(const std::function<void()>& f, const std::string& names) {
  try {
    f();
    ADD_FAILURE() << "accepted; expected an error naming " << names;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(names), std::string::npos) << e.what();
  }
}

TEST(Bootstrap, BadInputIsRefusedNamingItsValues) {
  const std::vector<double> v = {1, 2, 3, 4};
  const Clusters two = {{0, 2}, {2, 4}};
  ExpectRefused([&] { BootstrapErrors(std::vector<std::vector<double>>{}, two); }, "no seeds");
  ExpectRefused([&] { BootstrapErrors(std::vector<double>{}, two); }, "no errors");
  ExpectRefused([&] { BootstrapErrors(v, {{0, 2}, {3, 4}}); }, "cluster 1 is [3, 4), expected a non-empty one from 2");
  ExpectRefused([&] { BootstrapErrors(v, {{0, 2}, {2, 2}, {2, 4}}); }, "cluster 1 is [2, 2)");
  ExpectRefused([&] { BootstrapErrors(v, {{0, 3}}); }, "cover [0, 3) but there are 4 values");
  ExpectRefused([&] { BootstrapErrors(v, {}); }, "no clusters");
  ExpectRefused([&] { BootstrapErrors({v, {1, 2, 3}}, two); }, "seed 1 has 3 errors, seed 0 has 4");
  ExpectRefused([&] { BootstrapErrors({1, std::nan(""), 3, 4}, two); }, "error 1 is nan");
  ExpectRefused([&] { BootstrapErrors({1, 2, INFINITY, 4}, two); }, "error 2 is inf");
  ExpectRefused([&] { BootstrapErrors(v, two, {0, 1, 0.95}); }, "draws 0");
  ExpectRefused([&] { BootstrapErrors(v, two, {100, 1, 1.0}); }, "level 1 ");
  ExpectRefused([&] { BootstrapDifference({v}, {{1, 2, 3}}, two); }, "A has 4 errors per seed, B 3");
  ExpectRefused([&] { BootstrapDifference({v}, {{1, 2, 3, NAN}}, two); }, "B seed 0 error 3 is nan");
}

TEST(Bootstrap, TheTestSplitsClustersAreItsMoves) {
  const Split test = LoadSplit(blocks::testing::DataDir(), "test");
  const Clusters c = MoveClusters(test);
  ASSERT_EQ(c.size(), 80u);
  for (size_t k = 0; k < c.size(); ++k) {
    EXPECT_EQ(c[k].second - c[k].first, 9);
    for (int i = c[k].first + 1; i < c[k].second; ++i) {
      EXPECT_EQ(test.examples[static_cast<size_t>(i)].task, test.examples[static_cast<size_t>(c[k].first)].task);
      EXPECT_EQ(test.examples[static_cast<size_t>(i)].move, test.examples[static_cast<size_t>(c[k].first)].move);
    }
  }
}

}  // namespace test_bootstrap
}  // namespace blocks::learn
