#include "blocks/learn/bootstrap.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <string>

#include "blocks/learn/tensor.h"

namespace blocks::learn {

namespace {

std::string Num(double x) {
  std::ostringstream os;
  os << x;
  return os.str();
}

size_t CheckSeeds(const std::vector<std::vector<double>>& by_seed, const char* what) {
  if (by_seed.empty()) throw std::invalid_argument(std::string("bootstrap: no seeds of ") + what);
  const size_t n = by_seed[0].size();
  if (n == 0) throw std::invalid_argument(std::string("bootstrap: no errors in ") + what);
  for (size_t s = 0; s < by_seed.size(); ++s) {
    if (by_seed[s].size() != n)
      throw std::invalid_argument(std::string("bootstrap: ") + what + " seed " + std::to_string(s) + " has " +
                                  std::to_string(by_seed[s].size()) + " errors, seed 0 has " + std::to_string(n));
    for (size_t i = 0; i < n; ++i)
      if (!std::isfinite(by_seed[s][i]))
        throw std::invalid_argument(std::string("bootstrap: ") + what + " seed " + std::to_string(s) + " error " +
                                    std::to_string(i) + " is " + Num(by_seed[s][i]));
  }
  return n;
}

void CheckOptions(const BootstrapOptions& o) {
  if (o.draws < 1) throw std::invalid_argument("bootstrap: draws " + std::to_string(o.draws) + " (at least 1)");
  if (!(o.level > 0 && o.level < 1)) throw std::invalid_argument("bootstrap: level " + Num(o.level) + " (in (0, 1))");
}

// One seed's values laid out for a resample given as per-cluster counts: the values sorted with
// their clusters (the median is a weighted one, one pass), and each cluster's sum (the mean).
class SeedValues {
 public:
  SeedValues(const std::vector<double>& values, const Clusters& clusters) : sum_(clusters.size(), 0.0) {
    std::vector<int> cluster_of(values.size());
    for (size_t k = 0; k < clusters.size(); ++k)
      for (int i = clusters[k].first; i < clusters[k].second; ++i) {
        cluster_of[static_cast<size_t>(i)] = static_cast<int>(k);
        sum_[k] += values[static_cast<size_t>(i)];
      }
    std::vector<size_t> order(values.size());
    std::iota(order.begin(), order.end(), size_t{0});
    std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return values[a] < values[b]; });
    for (size_t i : order) {
      sorted_.push_back(values[i]);
      sorted_cluster_.push_back(cluster_of[i]);
    }
  }

  // The median of the resample in which cluster k appears counts[k] times (`total` values).
  double Median(const std::vector<int>& counts, int64_t total) const {
    const int64_t low = (total - 1) / 2, high = total / 2;  // 0-based ranks of the middle values
    int64_t seen = 0;
    size_t j = 0;
    for (; j < sorted_.size(); ++j) {
      seen += counts[static_cast<size_t>(sorted_cluster_[j])];
      if (seen > low) break;
    }
    BLOCKS_CHECK(j < sorted_.size(), "bootstrap: the resample's ranks run past its values");
    const double a = sorted_[j];
    if (seen > high) return a;  // both middle ranks hold copies of the same value
    for (++j; j < sorted_.size(); ++j)
      if (counts[static_cast<size_t>(sorted_cluster_[j])] > 0) return 0.5 * (a + sorted_[j]);
    BLOCKS_CHECK(false, "bootstrap: no value at the resample's upper middle rank");
    return a;
  }

  double Mean(const std::vector<int>& counts, int64_t total) const {
    double s = 0;
    for (size_t k = 0; k < sum_.size(); ++k) s += counts[k] * sum_[k];
    return s / static_cast<double>(total);
  }

 private:
  std::vector<double> sorted_;
  std::vector<int> sorted_cluster_;
  std::vector<double> sum_;
};

// The draws' statistics of one set of seeds, averaged over them.
struct Statistics {
  explicit Statistics(const std::vector<std::vector<double>>& by_seed, const Clusters& clusters) {
    for (const auto& v : by_seed) seeds.emplace_back(v, clusters);
  }
  void Add(const std::vector<int>& counts, int64_t total) {
    double med = 0, mean = 0;
    for (const SeedValues& s : seeds) {
      med += s.Median(counts, total);
      mean += s.Mean(counts, total);
    }
    medians.push_back(med / static_cast<double>(seeds.size()));
    means.push_back(mean / static_cast<double>(seeds.size()));
  }
  std::vector<SeedValues> seeds;
  std::vector<double> medians, means;
};

// Calls add(counts, total) for each draw (the header's procedure).
template <typename Add>
void Draw(const Clusters& clusters, const BootstrapOptions& o, Add add) {
  const int k = static_cast<int>(clusters.size());
  Rng rng(o.seed);
  std::vector<int> counts(clusters.size());
  for (int b = 0; b < o.draws; ++b) {
    std::fill(counts.begin(), counts.end(), 0);
    int64_t total = 0;
    for (int j = 0; j < k; ++j) {
      const int c = rng.Below(k);
      ++counts[static_cast<size_t>(c)];
      total += clusters[static_cast<size_t>(c)].second - clusters[static_cast<size_t>(c)].first;
    }
    add(counts, total);
  }
}

double Quantile(const std::vector<double>& sorted, double p) {
  const double h = (static_cast<double>(sorted.size()) - 1) * p;
  const size_t i = static_cast<size_t>(std::floor(h));
  if (i + 1 >= sorted.size()) return sorted.back();
  return sorted[i] + (h - static_cast<double>(i)) * (sorted[i + 1] - sorted[i]);
}

Interval Percentile(std::vector<double> draws, double level) {
  std::sort(draws.begin(), draws.end());
  return {Quantile(draws, (1 - level) / 2), Quantile(draws, (1 + level) / 2)};
}

double TwoSidedP(const std::vector<double>& d) {
  double at_most = 1, at_least = 1;
  for (double x : d) {
    at_most += x <= 0;
    at_least += x >= 0;
  }
  return std::min(1.0, 2 * std::min(at_most, at_least) / (static_cast<double>(d.size()) + 1));
}

ErrorSummary Point(const std::vector<std::vector<double>>& by_seed) {
  ErrorSummary p;
  for (const auto& v : by_seed) {
    const ErrorSummary s = Summarize(v);
    p.median += s.median;
    p.mean += s.mean;
  }
  p.median /= static_cast<double>(by_seed.size());
  p.mean /= static_cast<double>(by_seed.size());
  p.n = static_cast<int>(by_seed[0].size());
  return p;
}

}  // namespace

void CheckClusters(const Clusters& clusters, size_t n) {
  if (clusters.empty()) throw std::invalid_argument("bootstrap: no clusters (for " + std::to_string(n) + " values)");
  int at = 0;
  for (size_t k = 0; k < clusters.size(); ++k) {
    const auto [begin, end] = clusters[k];
    if (begin != at || end <= begin)
      throw std::invalid_argument("bootstrap: cluster " + std::to_string(k) + " is [" + std::to_string(begin) + ", " +
                                  std::to_string(end) + "), expected a non-empty one from " + std::to_string(at) +
                                  " (clusters must cover [0, n) in order)");
    at = end;
  }
  if (static_cast<size_t>(at) != n)
    throw std::invalid_argument("bootstrap: the clusters cover [0, " + std::to_string(at) + ") but there are " +
                                std::to_string(n) + " values");
}

Clusters MoveClusters(const Split& split) {
  Clusters c(split.moves.begin(), split.moves.end());
  CheckClusters(c, split.examples.size());  // (the loader's invariant)
  return c;
}

Clusters SingletonClusters(int n) {
  Clusters c;
  for (int i = 0; i < n; ++i) c.emplace_back(i, i + 1);
  return c;
}

ErrorEstimate BootstrapErrors(const std::vector<std::vector<double>>& errors_by_seed, const Clusters& clusters,
                              const BootstrapOptions& options) {
  CheckOptions(options);
  CheckClusters(clusters, CheckSeeds(errors_by_seed, "the errors"));
  Statistics st(errors_by_seed, clusters);
  Draw(clusters, options, [&](const std::vector<int>& counts, int64_t total) { st.Add(counts, total); });
  ErrorEstimate e;
  e.point = Point(errors_by_seed);
  e.median_ci = Percentile(st.medians, options.level);
  e.mean_ci = Percentile(st.means, options.level);
  return e;
}

Difference BootstrapDifference(const std::vector<std::vector<double>>& a_by_seed,
                               const std::vector<std::vector<double>>& b_by_seed, const Clusters& clusters,
                               const BootstrapOptions& options) {
  CheckOptions(options);
  const size_t n = CheckSeeds(a_by_seed, "A");
  if (CheckSeeds(b_by_seed, "B") != n)
    throw std::invalid_argument("bootstrap: A has " + std::to_string(n) + " errors per seed, B " +
                                std::to_string(b_by_seed[0].size()) + " (a paired comparison needs the same instructions)");
  CheckClusters(clusters, n);
  Statistics a(a_by_seed, clusters), b(b_by_seed, clusters);
  Draw(clusters, options, [&](const std::vector<int>& counts, int64_t total) {
    a.Add(counts, total);
    b.Add(counts, total);
  });
  std::vector<double> dmed(a.medians.size()), dmean(a.means.size());
  for (size_t i = 0; i < dmed.size(); ++i) {
    dmed[i] = a.medians[i] - b.medians[i];
    dmean[i] = a.means[i] - b.means[i];
  }
  const ErrorSummary pa = Point(a_by_seed), pb = Point(b_by_seed);
  Difference d;
  d.median = pa.median - pb.median;
  d.mean = pa.mean - pb.mean;
  d.median_ci = Percentile(dmed, options.level);
  d.mean_ci = Percentile(dmean, options.level);
  d.median_p = TwoSidedP(dmed);
  d.mean_p = TwoSidedP(dmean);
  return d;
}

}  // namespace blocks::learn
