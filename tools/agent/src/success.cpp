#include "blocks/agent/success.h"

#include <stdexcept>

#include "blocks/agent/episode.h"

namespace blocks::agent {

bool RightBlock(const MoveRecord& r) {
  if (!r.gold) throw std::logic_error("success of '" + r.name + "' without a gold move");
  return r.physics.grasped_block == r.gold->block;
}

bool Succeeded(const MoveRecord& r) { return RightBlock(r) && r.PlacementErrorVsGold() <= kSuccessRadiusBlocks; }

learn::Clusters MoveClustersOf(const std::vector<MoveRecord>& records) {
  learn::Clusters c;
  for (size_t i = 0; i < records.size(); ++i) {
    const bool same = i > 0 && records[i].task == records[i - 1].task && records[i].move == records[i - 1].move;
    if (same)
      c.back().second = static_cast<int>(i + 1);
    else
      c.emplace_back(static_cast<int>(i), static_cast<int>(i + 1));
  }
  return c;
}

namespace {

std::vector<double> Points(const std::vector<MoveRecord>& records, bool (*test)(const MoveRecord&)) {
  std::vector<double> v;
  v.reserve(records.size());
  for (const MoveRecord& r : records) v.push_back(test(r) ? 100.0 : 0.0);
  return v;
}

}  // namespace

std::vector<double> SuccessPoints(const std::vector<MoveRecord>& records) { return Points(records, &Succeeded); }
std::vector<double> RightBlockPoints(const std::vector<MoveRecord>& records) { return Points(records, &RightBlock); }

RateEstimate EstimateRate(const std::vector<double>& points, const learn::Clusters& clusters) {
  const learn::ErrorEstimate e = learn::BootstrapErrors(points, clusters);
  RateEstimate r;
  r.n = static_cast<int>(points.size());
  for (const double p : points) r.count += p > 0;
  r.percent = e.point.mean;
  r.ci95 = e.mean_ci;
  return r;
}

}  // namespace blocks::agent
