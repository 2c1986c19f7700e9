// `blocks score`: any model's predictions (a JSON Lines file, agent/predictions.h) scored with the
// literature's metric, optionally executed in physics (the same episode batch as `simulate`) with
// the usual images, so that `blocks view` browses the result.
#include <algorithm>
#include <cstdio>

#include "blocks/agent/predictions.h"
#include "blocks/learn/model_io.h"
#include "common/files.h"
#include "common/util.h"
#include "experiments/paper_rows.h"
#include "cli/commands.h"
#include "experiments/episode_batch.h"
#include "experiments/episode_log.h"
#include "experiments/physics_rows.h"
#include "experiments/error_rows.h"
#include "experiments/test_ledger.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct ScoreOpts {
  std::string predictions, split = "test", out, data;
  bool physics = false, images = false, animate = false, allow_partial = false;
  int jobs = 1;
};

void RunScore(const ScoreOpts& o) {
  if (o.physics && o.out.empty()) throw std::invalid_argument("--physics needs --out DIR (the episodes' folder)");
  const learn::Split split = learn::LoadSplit(ResolveData(o.data), o.split);
  // Everything is checked before anything is written.
  const agent::PredictionSet set = agent::ReadPredictions(o.predictions, split, o.allow_partial);
  const agent::PredictionScore score = agent::ScorePredictions(set, split);
  const int n = static_cast<int>(score.indices.size());
  if (!o.out.empty()) {
    // A folder of episodes belongs to the run that wrote them: a score without them would sit
    // beside another run's episodes (a --physics run checks its identity in the batch).
    if (!o.physics && (fs::exists(fs::path(o.out) / "run.json") || fs::exists(fs::path(o.out) / "episodes.jsonl")))
      throw std::runtime_error(o.out + " holds a run's episodes (run.json, episodes.jsonl): score into another folder, or "
                               "repeat that run's --physics");
    MakeOutputDirectory(o.out);
  }
  std::printf("%s split: %d of %zu instructions scored from %s; error in block lengths (0.1524 m)\n", o.split.c_str(), n,
              split.examples.size(), o.predictions.c_str());
  if (n < static_cast<int>(split.examples.size()))
    std::fprintf(stderr, "blocks: warning: %zu instructions have no prediction (first: %s); the figures are of the %d given "
                 "(--allow-partial)\n", split.examples.size() - static_cast<size_t>(n), agent::FirstFew(set.Missing()).c_str(), n);
  // The intervals resample the moves of the instructions scored (a partial file: the moves it has).
  learn::Clusters clusters;
  for (const auto& [begin, end] : split.moves) {
    const auto first = std::lower_bound(score.indices.begin(), score.indices.end(), begin);
    const auto last = std::lower_bound(score.indices.begin(), score.indices.end(), end);
    if (first != last)
      clusters.emplace_back(static_cast<int>(first - score.indices.begin()), static_cast<int>(last - score.indices.begin()));
  }
  const std::string label = fs::path(o.predictions).filename().string();
  const ErrorRow row = MakeErrorRow(label, {score.source_errors}, {score.target_errors}, clusters);
  // A test read goes on the ledger before any of its figures is shown or written.
  if (o.split == "test") {
    char crc[16];
    std::snprintf(crc, sizeof crc, "%08x", set.checksum);
    AppendTestLedger({{fs::absolute(o.predictions), std::string("predictions_crc32=") + crc}},
                     json::array({LedgerRow(label + " score", score.source, score.target)}));
  }
  std::printf("%s", ErrorTableHeader().c_str());
  for (const char* id : {"M1", "M2", "auto"}) std::printf("%s\n", FormatPaperErrorRow(*FindPaperRow(id)).c_str());
  std::printf("%s\n", FormatErrorRow(row).c_str());
  for (const auto& [what, off] : {std::pair<const char*, const std::vector<int>*>{"source", &score.source_off_board},
                                  {"target", &score.target_off_board}})
    if (!off->empty())
      std::printf("%zu predicted %s point(s) lie off the board (|x| or |z| > %.1f m, or y outside 0..%.1f m), scored as given: "
                  "instructions %s\n", off->size(), what, learn::kMaxAbsXZ, learn::kMaxHeight, agent::FirstFew(*off).c_str());
  // As `eval --json` writes its files, so that `compare` pairs a score with an eval or another score.
  json report = ErrorFileJson(split);
  json row_json = ErrorRowJson(row);
  row_json["model"] = label;
  report.update({{"n", n},
                 {"clusters", clusters},
                 {"indices", score.indices},
                 {"split_size", split.examples.size()},
                 {"partial", n < static_cast<int>(split.examples.size())},
                 {"predictions", fs::absolute(o.predictions).lexically_normal().string()},
                 {"predictions_crc32", set.checksum},
                 {"rows", json::array({row_json})},
                 {"off_board", {{"source", score.source_off_board}, {"target", score.target_off_board}}}});
  if (o.out.empty()) return;
  if (o.physics) {
    EpisodeBatch batch;
    batch.command = "score --physics";
    batch.out = o.out;
    batch.identity = {{"predictions", report["predictions"]}, {"predictions_crc32", set.checksum}, {"split", o.split},
                      {"images", o.images}, {"data_crc32", split.checksum}, {"split_size", split.examples.size()}};
    if (o.animate) batch.identity["animate"] = true;
    batch.split = &split;
    batch.indices = score.indices;
    batch.plans.resize(split.examples.size());
    for (const int i : score.indices) {
      const agent::Prediction& p = *set.by_index[static_cast<size_t>(i)];
      batch.plans[static_cast<size_t>(i)] = agent::PointPlan(p.source, p.target, p.grasp);
    }
    batch.images = o.images;
    batch.animate = o.animate;
    batch.jobs = o.jobs;
    report["physics"] = agent::ToJson(RunEpisodeBatch(batch));
    // Each instruction's placement and success beside its errors (the same instructions, in order).
    std::vector<agent::MoveRecord> episodes = ReadEpisodeLog(batch.out / "episodes.jsonl", false);
    std::sort(episodes.begin(), episodes.end(), [](const auto& a, const auto& b) { return a.index < b.index; });
    report["rows"][0].update(PhysicsRowJson(episodes, clusters));
  }
  // Two scorings into one folder would race on score.json (a physics run also holds the folder's lock).
  const DirectoryLock lock(o.out, "score.json");
  learn::WriteFileAtomic(fs::path(o.out) / "score.json", report.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  std::printf("wrote %s/score.json\n", o.out.c_str());
}

}  // namespace

void RegisterScore(CLI::App* app) {
  auto* cmd = app->add_subcommand("score", "Score any model's predictions (JSON Lines) on a split, optionally in physics");
  auto o = std::make_shared<ScoreOpts>();
  cmd->add_option("--predictions", o->predictions,
                  "JSON Lines, one line per instruction: {\"split\": \"test\", \"index\": i, \"source\": [x, y, z], "
                  "\"target\": [x, y, z]} (metres; optional \"grasp\": [x, y, z], where the move grasps)")
      ->required();
  cmd->add_option("--split", o->split, "dev or test")->check(CLI::IsMember({"dev", "test"}))->required();
  cmd->add_option("--out", o->out, "Write DIR/score.json (with --physics also the episodes, as simulate writes them)");
  cmd->add_option("--data", o->data, "Data directory");
  auto* physics = cmd->add_flag("--physics", o->physics,
                                "Execute every predicted move in physics: placement error, grasped block, fallen blocks, "
                                "success (the gold block at rest within 1 block length of the gold target), each per "
                                "instruction in score.json for blocks compare (DIR/episodes.jsonl, summary.json; resumable)");
  auto* images = cmd->add_flag("--images", o->images, "With --physics: also DIR/images/episode_N.png")->needs(physics);
  cmd->add_flag("--animate", o->animate, "With --images: also DIR/images/episode_N.gif")->needs(images);
  cmd->add_option("--jobs", o->jobs, "Parallel episodes (--physics)")->check(CLI::Range(1, 64));
  cmd->add_flag("--allow-partial", o->allow_partial, "Score the instructions given when some have no prediction (with a warning)");
  cmd->callback([o] { RunScore(*o); });
}

}  // namespace blocks::tools
