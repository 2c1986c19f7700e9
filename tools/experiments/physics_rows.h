// Per-instruction physics beside the per-instruction model errors, so that `blocks compare` pairs
// placement error and success as it pairs source and target errors: a row's
//   "placement": {"median", "median_ci95", "mean", "mean_ci95", "errors": [...]}   (vs gold, block lengths)
//   "success", "right_block": {"count", "n", "rate_percent", "ci95", "per_instruction": [booleans]}
// (agent/success.h defines both). `score --physics` adds them to score.json's row; every episode
// batch's summary.json (simulate, score --physics, merge) is itself such a file of rows.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "blocks/agent/episode.h"
#include "blocks/learn/bootstrap.h"

namespace blocks::tools {

// The three fields above of `records` (one per instruction, in index order), the intervals over
// `clusters` (positions in `records`). Throws std::invalid_argument for a record without gold.
nlohmann::json PhysicsRowJson(const std::vector<agent::MoveRecord>& records, const learn::Clusters& clusters);

// An error file's fields of a batch's records (sorted by index here): "n", "indices", "clusters"
// (agent::MoveClustersOf) and "rows": [{"model": `model`, "source", "target" (the model's errors),
// and PhysicsRowJson}]. The caller's summary holds "split" and "data_crc32".
nlohmann::json EpisodeErrorFileJson(std::vector<agent::MoveRecord> records, const std::string& model);

// The row's "model" of a batch's summary: its models' or predictions' file name (run.json's "models",
// "predictions"), else "episodes".
std::string SummaryModelLabel(const nlohmann::json& meta);

// "success (the gold block within 1 block length of the gold target) 40.1% [36.2, 44.0] of 720
// moves; the gold block grasped 54.4% [50.1, 58.3]", as simulate and score --physics print it.
std::string FormatSuccessLine(const agent::RunSummary& summary);

}  // namespace blocks::tools
