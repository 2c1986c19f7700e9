// A batch of single-move episodes into one folder, for `simulate` (a model pair's plans) and
// `score --physics` (any model's predicted points): episodes.jsonl (one line per episode,
// appended whole), run.json (the run's identity), summary.json and error_cdf.png, and with images
// images/episode_N.png (and .gif). The folder is locked; a run of the same identity resumes, keeping
// every finished line; another run's folder is refused.
#pragma once

#include <filesystem>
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
};

// Runs what the folder lacks, then writes the summary of every episode in it. A resumed log whose
// lines are not unique episodes of `indices` is refused (naming the line), as is one written by
// another run. Throws std::runtime_error "interrupted" after Ctrl-C (finished episodes kept).
agent::RunSummary RunEpisodeBatch(const EpisodeBatch& batch);

// summary.json (meta + the summary) and error_cdf.png, written whole; prints the figures.
agent::RunSummary WriteSummary(const std::filesystem::path& dir, std::vector<agent::MoveRecord> episodes,
                               const nlohmann::json& meta);

}  // namespace blocks::tools
