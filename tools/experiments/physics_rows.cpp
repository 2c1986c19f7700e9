#include "experiments/physics_rows.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>

#include "blocks/agent/success.h"
#include "experiments/error_rows.h"

namespace blocks::tools {

using nlohmann::json;

namespace {

json RateRowJson(const std::vector<double>& points, const learn::Clusters& clusters) {
  json j = agent::RateJson(agent::EstimateRate(points, clusters));
  json values = json::array();
  for (const double p : points) values.push_back(p > 0);
  j["per_instruction"] = std::move(values);
  return j;
}

}  // namespace

json PhysicsRowJson(const std::vector<agent::MoveRecord>& records, const learn::Clusters& clusters) {
  std::vector<double> placement;
  for (const agent::MoveRecord& r : records) placement.push_back(r.PlacementErrorVsGold());
  ErrorSide side;
  side.estimate = learn::BootstrapErrors(placement, clusters);
  side.errors_by_seed = {std::move(placement)};
  return {{"placement", ErrorSideJson(side)},
          {"success", RateRowJson(agent::SuccessPoints(records), clusters)},
          {"right_block", RateRowJson(agent::RightBlockPoints(records), clusters)}};
}

json EpisodeErrorFileJson(std::vector<agent::MoveRecord> records, const std::string& model) {
  std::stable_sort(records.begin(), records.end(), [](const auto& a, const auto& b) { return a.index < b.index; });
  const learn::Clusters clusters = agent::MoveClustersOf(records);
  std::vector<double> source, target;
  std::vector<int> indices;
  for (const agent::MoveRecord& r : records) {
    source.push_back(r.ModelError(learn::Quantity::kSource));
    target.push_back(r.ModelError(learn::Quantity::kTarget));
    indices.push_back(r.index);
  }
  const ErrorRow errors = MakeErrorRow(model, {source}, {target}, clusters);
  json row = ErrorRowJson(errors);
  row["model"] = model;
  row.update(PhysicsRowJson(records, clusters));
  return {{"n", records.size()}, {"indices", indices}, {"clusters", clusters}, {"rows", json::array({row})}};
}

std::string SummaryModelLabel(const json& meta) {
  for (const char* key : {"models", "predictions"})
    if (meta.is_object() && meta.contains(key) && meta[key].is_string())
    {
      std::filesystem::path p = std::filesystem::path(meta[key].get<std::string>()).lexically_normal();
      if (!p.has_filename()) p = p.parent_path();  // "DIR/"
      return p.filename().string();
    }
  return "episodes";
}

std::string FormatSuccessLine(const agent::RunSummary& s) {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "success (the gold block at rest within %.0f block length of the gold target) %.1f%% [%.1f, %.1f] of %d "
                "episodes; the gold block grasped %.1f%% [%.1f, %.1f]",
                agent::kSuccessRadiusBlocks, s.success.percent, s.success.ci95.lo, s.success.ci95.hi, s.success.n,
                s.right_block.percent, s.right_block.ci95.lo, s.right_block.ci95.hi);
  return buf;
}

}  // namespace blocks::tools
