// A batch of single-move episodes into one folder, for `simulate` (a model pair's plans) and
// `score --physics` (any model's predicted points): episodes.jsonl (one line per episode,
// appended whole), run.json (the run's identity), summary.json and error_cdf.png, and with images
// images/episode_N.png (and .gif). The folder is locked; a run of the same identity resumes, keeping
// every finished line; another run's folder is refused.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "blocks/agent/episode.h"
#include "blocks/learn/data.h"

namespace blocks::tools {

struct EpisodeBatch {
  std::string command = "simulate";  // who writes such folders, for messages ("score --physics")
  std::filesystem::path out;
  nlohmann::json identity;  // run.json: what the results are of (a resume must match it exactly)
  const learn::Split* split = nullptr;
  std::vector<int> indices;             // the episodes to run (example indices), ascending
  std::vector<agent::MovePlan> plans;   // per example of the split (only those in `indices` are read)
  std::string models;                   // recorded as each episode's models ("" for predictions)
  agent::Protocol protocol = agent::Protocol::kNone;
  bool images = false, animate = false;
  int jobs = 1;
  // Called once the folder is claimed and its log checked, before any episode runs (simulate: the
  // test ledger's line, since each episode's record, with its errors, is written as it finishes).
  std::function<void()> before_running;
};

// Two identities (run.json) of one run: equal, or equal but for the paths of the models, region
// classifiers and advisor when every model's fingerprint is the same (a byte-identical copy of the
// models at another path is the same run).
bool SameRun(const nlohmann::json& a, const nlohmann::json& b);
// "a simulate --whole-tasks run (models M, split S, protocol P)", for messages.
std::string DescribeRun(const nlohmann::json& identity);

// One folder, one run: claims `out` (locked by the caller) for the run `identity` (written by
// `command`). A folder whose run.json is of the same run (SameRun) is resumed or rewritten by it
// and its identity returned; one of another run is refused naming both; one without run.json but
// with another run's files (episodes.jsonl, summary.json, tasks.json, score.json, except those in
// `own_files`) is refused naming them; otherwise run.json is written and `identity` returned.
nlohmann::json ClaimRunFolder(const std::filesystem::path& out, const nlohmann::json& identity, const std::string& command,
                              const std::vector<std::string>& own_files = {});

// Runs what the folder lacks, then writes the summary of every episode in it. A resumed log whose
// lines are not unique episodes of `indices` is refused (naming the line), as is one written by
// another run. Throws std::runtime_error "interrupted" after Ctrl-C (finished episodes kept).
agent::RunSummary RunEpisodeBatch(const EpisodeBatch& batch);

// summary.json (meta + the summary) and error_cdf.png, written whole; prints the figures (naming
// the folder as `shown`, when it is written elsewhere first).
agent::RunSummary WriteSummary(const std::filesystem::path& dir, std::vector<agent::MoveRecord> episodes,
                               const nlohmann::json& meta, const std::filesystem::path& shown = {});

}  // namespace blocks::tools
