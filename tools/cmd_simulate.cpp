// `blocks simulate`: every episode of a split, headless, one JSON line per episode, resumable and
// shardable; `blocks merge`: joins shards. Each writes summary.json and an error-CDF plot.
#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>

#include "blocks/agent/episode.h"
#include "blocks/agent/evaluate.h"
#include "blocks/learn/model_io.h"
#include "blocks/render/plot.h"
#include "cli_util.h"
#include "test_ledger.h"
#include "episode_log.h"
#include "task_batch.h"
#include "commands.h"
#include "episode_images.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::atomic<bool> g_interrupted{false};
extern "C" void OnSigint(int) { g_interrupted = true; }

struct SimulateOpts {
  std::string models, split = "test", protocol = "none", out, data, shard = "0/1", regions, advisor;
  bool images = false;
  bool animate = false;
  bool no_follow = false;
  bool whole_tasks = false;
  int jobs = 1;
};


agent::RunSummary WriteSummary(const fs::path& dir, std::vector<agent::MoveRecord> eps, const json& meta) {
  std::sort(eps.begin(), eps.end(), [](const auto& a, const auto& b) { return a.index < b.index; });
  const agent::RunSummary sum = agent::Summarize(eps);
  json s = meta;
  s.update(agent::ToJson(sum));
  learn::WriteFileAtomic(dir / "summary.json", s.dump(2) + "\n");
  std::vector<double> ms, mt, pg;
  for (const auto& e : eps) {
    ms.push_back(e.ModelError(learn::Quantity::kSource));
    mt.push_back(e.ModelError(learn::Quantity::kTarget));
    pg.push_back(e.PlacementErrorVsGold());
  }
  const render::Image plot = render::PlotCdf({{"model target error", mt, {0.12f, 0.47f, 0.71f}},
                                              {"model source error", ms, {1.0f, 0.5f, 0.05f}},
                                              {"physical placement vs gold", pg, {0.84f, 0.15f, 0.16f}}},
                                             "error (block lengths)", 10.0);
  render::WritePng(dir / "error_cdf.png", plot, {{"Title", "error CDF"}});
  std::printf("%d episodes: model error source %.2f / %.2f, target %.2f / %.2f (median / mean); physical placement vs "
              "gold %.2f / %.2f, vs prediction %.2f / %.2f; gold block grasped %d; %d block(s) fell\n",
              sum.episodes, sum.model_source.median, sum.model_source.mean, sum.model_target.median, sum.model_target.mean,
              sum.placement_vs_gold.median, sum.placement_vs_gold.mean, sum.placement_vs_prediction.median,
              sum.placement_vs_prediction.mean, sum.grasped_gold_block, sum.blocks_fallen);
  if (sum.target_advice_given > 0)
    std::printf("target advice given in %d episodes (%s): the block came to rest inside the advised region in %d\n",
                sum.target_advice_given, meta.value("follow", false) ? "followed" : "not followed", sum.rest_in_advised_region);
  std::printf("wrote %s/summary.json and %s/error_cdf.png\n", dir.c_str(), dir.c_str());
  return sum;
}


std::pair<int, int> ParseShard(const std::string& s) {
  int i = -1, n = -1;
  char slash = 0;
  std::stringstream ss(s);
  if (!(ss >> i >> slash >> n) || slash != '/' || !ss.eof() || n < 1 || i < 0 || i >= n)
    throw std::invalid_argument("--shard '" + s + "': expected i/n with 0 <= i < n");
  return {i, n};
}

void RunSimulate(const SimulateOpts& o) {
  const auto [shard, shards] = ParseShard(o.shard);
  agent::LoadOptions lo;
  lo.regions_dir = o.regions;
  lo.advisor_dir = o.advisor;
  const agent::ModelSet models = agent::ModelSet::Load(o.models, lo);
  const agent::Protocol protocol = agent::ParseProtocol(o.protocol);
  if (!agent::ProtocolFits(protocol, models.advice()))
    throw std::invalid_argument(o.models + ": --protocol " + o.protocol + " needs models trained for it (these: " +
                                learn::AdviceProtocolName(models.advice()) + ")");
  const learn::Split split = learn::LoadSplit(ResolveData(o.data), o.split);
  // The advice sources before the folder is touched: a protocol these models cannot serve is
  // refused with nothing written. The person's sentences are seeded 1 (source) and 2 (target),
  // as `blocks eval` seeds them.
  std::vector<std::unique_ptr<agent::AdviceSource>> sources;
  for (const auto q : learn::kQuantities)
    sources.push_back(agent::MakeAdviceSource(protocol, agent::AdviceMode::kWhenWrong, q == learn::Quantity::kSource ? 1 : 2,
                                              models.Coordinate(q)));
  // One run per folder: a second one would write every episode again.
  const DirectoryLock folder_lock(o.out);
  const agent::FollowSettings follow = agent::FollowFor(protocol, models, o.no_follow);
  json meta = {{"models", fs::absolute(o.models).lexically_normal().string()}, {"split", o.split},
                     {"protocol", o.protocol}, {"shard", o.shard}, {"images", o.images},
                     {"follow", follow.enabled},
                     // The run's identity: a resume must be of the same models and data.
                     {"model_fingerprints", models.Fingerprint()}, {"data_crc32", split.checksum},
                     {"split_size", split.examples.size()}};
  if (o.animate) meta["animate"] = true;  // only when set: earlier runs' identities stay valid
  if (!o.regions.empty()) meta["regions"] = fs::absolute(o.regions).lexically_normal().string();
  if (!o.advisor.empty()) meta["advisor"] = fs::absolute(o.advisor).lexically_normal().string();
  const fs::path meta_file = fs::path(o.out) / "run.json";
  const fs::path lines = fs::path(o.out) / "episodes.jsonl";
  if (fs::exists(meta_file)) {
    const json old = ReadJsonFile(meta_file, "a run description");
    if (old != meta)
      throw std::runtime_error(o.out + " holds another run (" + old.dump() + ", this one is " + meta.dump() +
                               "); use a fresh --out directory");
  } else {
    if (fs::exists(lines))
      throw std::runtime_error(lines.string() + " was not written by simulate (no run.json beside it); use a fresh --out directory");
    learn::WriteFileAtomic(meta_file, meta.dump(2) + "\n");
  }
  std::vector<agent::MoveRecord> done = ReadEpisodeLog(lines, true);
  std::set<int> have;
  for (const auto& e : done) have.insert(e.index);

  // Plans for the whole split at once (batched), with the protocol's advice.
  std::vector<const learn::Example*> exs;
  for (const auto& ex : split.examples) exs.push_back(&ex);
  std::vector<agent::MovePlan> plans(exs.size());
  for (const auto q : learn::kQuantities) {
    const auto p = agent::PlanWithSource(models.Coordinate(q), exs, sources[static_cast<size_t>(q)].get(), follow);
    for (size_t i = 0; i < exs.size(); ++i) plans[i].of(q) = p[i];
  }
  std::vector<int> todo;
  for (int i = 0; i < static_cast<int>(exs.size()); ++i)
    if (i % shards == shard && !have.count(i)) todo.push_back(i);
  const int total = static_cast<int>(todo.size() + have.size());
  std::printf("simulate %s, %s, protocol %s, shard %s: %d episodes, %zu already done, %zu to run with %d job(s)\n",
              o.models.c_str(), o.split.c_str(), o.protocol.c_str(), o.shard.c_str(), total, have.size(), todo.size(), o.jobs);
  const int fd = ::open(lines.c_str(), O_WRONLY | O_APPEND | O_CREAT, 0644);
  if (fd < 0) throw std::runtime_error(lines.string() + ": cannot open for writing");
  g_interrupted = false;
  auto old_handler = std::signal(SIGINT, OnSigint);
  std::mutex mu;
  std::atomic<size_t> next{0};
  int finished = 0;
  std::string error;
  const auto t0 = std::chrono::steady_clock::now();
  auto worker = [&] {
    std::unique_ptr<render::Renderer> renderer;
    if (o.images) renderer = std::make_unique<render::Renderer>();
    for (size_t k = next++; k < todo.size() && !g_interrupted; k = next++) {
      const int i = todo[k];
      const learn::Example& ex = *exs[static_cast<size_t>(i)];
      agent::MoveRecord rec;
      try {
        agent::MoveContext c = agent::ContextOf(ex, o.split, i);
        c.models = models.dir().string();
        c.protocol = protocol;
        agent::EpisodeResult e = agent::RunEpisode(ex.world, plans[static_cast<size_t>(i)], c,
                                                   o.animate ? agent::Frames::kAnimate : agent::Frames::kNone);
        if (renderer) {
          const fs::path d = fs::path(o.out) / "images";
          fs::create_directories(d);
          const EpisodeImages im = RenderEpisode(*renderer, e, render::RenderOptions{});
          const fs::path img = d / ("episode_" + std::to_string(i) + ".png");
          render::WritePng(img, im.Sheet(), im.text);
          e.record.images = {img.string()};
          if (o.animate) {
            const fs::path gif = d / ("episode_" + std::to_string(i) + ".gif");
            render::WriteGif(gif, AnimateMove(*renderer, e.world_model, e.frames, e.record, &e.plan, "episode " + std::to_string(i), 512));
            e.record.images.push_back(gif.string());
          }
        }
        rec = std::move(e.record);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mu);
        error = "episode " + std::to_string(i) + ": " + e.what();
        g_interrupted = true;
        break;
      }
      const std::string line = agent::ToJson(rec).dump() + "\n";
      std::lock_guard<std::mutex> lock(mu);
      // One write() per line: a crash leaves at most one torn line, which resume cuts off.
      if (::write(fd, line.data(), line.size()) != static_cast<ssize_t>(line.size())) {
        error = lines.string() + ": write failed";
        g_interrupted = true;
        break;
      }
      done.push_back(std::move(rec));
      ++finished;
      const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const int n = static_cast<int>(todo.size());
      const int width = 30, filled = n > 0 ? width * finished / n : width;
      std::fprintf(stderr, "\r[%s%s] %d/%d  %.1f episodes/s  ETA %s   ", std::string(static_cast<size_t>(filled), '#').c_str(),
                   std::string(static_cast<size_t>(width - filled), '.').c_str(), finished, n, finished / el,
                   FormatDuration(el / finished * (n - finished)).c_str());
    }
  };
  std::vector<std::thread> threads;
  for (int j = 1; j < o.jobs; ++j) threads.emplace_back(worker);
  worker();
  for (auto& t : threads) t.join();
  ::fsync(fd);
  ::close(fd);
  std::signal(SIGINT, old_handler);
  const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::fprintf(stderr, "\n");
  if (!error.empty()) throw std::runtime_error(error + " (completed episodes are kept; re-run to resume)");
  if (g_interrupted) {
    std::printf("interrupted: %zu of %d episodes are in %s; run the same command to resume\n", done.size(), total,
                lines.c_str());
    throw std::runtime_error("interrupted");
  }
  std::printf("ran %d episodes in %.2f s (%.1f episodes/s)\n", finished, el, finished / std::max(el, 1e-9));
  json m = meta;
  m["episodes_per_s_last_run"] = finished / std::max(el, 1e-9);
  const agent::RunSummary sum = WriteSummary(o.out, done, m);
  if (o.split == "test")
    AppendTestLedger({{o.models, models.Fingerprint()}},
                     json::array({LedgerRow(models.name() + " simulate --protocol " + o.protocol + " --shard " + o.shard,
                                            sum.model_source, sum.model_target)}));
}

struct MergeOpts {
  std::vector<std::string> shards;
  std::string out;
  bool allow_partial = false;
};

void RunMerge(const MergeOpts& o) {
  std::map<int, agent::MoveRecord> by_index;
  std::map<int, std::string> from;  // index -> shard directory
  json meta;
  for (const auto& d : o.shards) {
    const fs::path run = fs::path(d) / "run.json";
    if (!fs::exists(run)) throw std::runtime_error(d + ": no run.json (not a simulate output directory)");
    json m = ReadJsonFile(run, "a run description");
    m.erase("shard");
    m.erase("episodes_per_s_last_run");
    if (!meta.is_null() && m != meta) throw std::runtime_error(d + ": a run of other models, split, data or protocol");
    meta = m;
    for (auto& e : ReadEpisodeLog(fs::path(d) / "episodes.jsonl", false)) {
      const int i = e.index;
      if (const auto it = from.find(i); it != from.end())
        throw std::runtime_error(d + ": episode " + std::to_string(i) + " is also in " + it->second +
                                 " (a shard given twice, or two runs of one shard)");
      from[i] = d;
      by_index[i] = std::move(e);
    }
  }
  // Every episode of the split exactly once.
  const int n = meta.value("split_size", -1);
  std::vector<int> missing;
  for (int i = 0; i < n; ++i)
    if (!by_index.count(i)) missing.push_back(i);
  if (n < 0 || !missing.empty()) {
    std::string msg = n < 0 ? std::string("the shards do not say how large their split is (run.json of an older simulate)")
                            : std::to_string(missing.size()) + " of " + std::to_string(n) + " episodes are missing (first: " +
                                  std::to_string(missing.front()) + "): a shard is incomplete or was not given";
    if (!o.allow_partial) throw std::runtime_error(msg + "; finish the shards, or --allow-partial");
    std::fprintf(stderr, "blocks: warning: %s; merging %zu episodes anyway (--allow-partial)\n", msg.c_str(), by_index.size());
    meta["partial"] = true;
  }
  const DirectoryLock folder_lock(o.out);
  std::string all;
  std::vector<agent::MoveRecord> eps;
  for (auto& [i, e] : by_index) {
    all += agent::ToJson(e).dump() + "\n";
    eps.push_back(e);
  }
  learn::WriteFileAtomic(fs::path(o.out) / "episodes.jsonl", all);
  meta["merged_from"] = o.shards;
  WriteSummary(o.out, eps, meta);
}

}  // namespace

void RegisterSimulate(CLI::App* app) {
  auto* cmd = app->add_subcommand("simulate", "Every episode of a split through prediction and physics, headless");
  auto o = std::make_shared<SimulateOpts>();
  cmd->add_option("--models", o->models, "Model directory")->required();
  cmd->add_option("--split", o->split, "dev or test")->check(CLI::IsMember({"train", "dev", "test"}));
  cmd->add_option("--protocol", o->protocol, "none; M4 or M5: a person names the gold quadrant, M6: a person says which way to move (each where the "
                  "prediction is in the wrong quadrant); M7: the region classifier's quadrant, with retry; M8: its top two; "
                  "M9: the quadrant-sized square centred at the baseline's own prediction")
      ->check(CLI::IsMember(agent::ProtocolNames()));
  cmd->add_option("--regions", o->regions, "M7, M8: directory of the region classifiers (default: the models')");
  cmd->add_option("--advisor", o->advisor, "M7-M9: a pair that takes no advice (e.g. `train auto`) self-generates the advice: its quadrant mass ranks the quadrants (M7, M8) and its prediction centres the square (M9), in place of the region classifiers and the network's own prediction");
  cmd->add_option("--out", o->out, "Output directory (resumes an interrupted run)")->required();
  cmd->add_option("--data", o->data, "Data directory");
  auto* images = cmd->add_flag("--images", o->images, "Also render images/episode_N.png");
  cmd->add_flag("--animate", o->animate, "With --images: also images/episode_N.gif, the move in physics (perspective view)")
      ->needs(images);
  cmd->add_flag("--no-follow", o->no_follow, "M5: use the network's advised predictions as they are (no FollowRestrictiveAdvice)");
  cmd->add_option("--jobs", o->jobs, "Parallel episodes")->check(CLI::Range(1, 64));
  cmd->add_option("--shard", o->shard, "i/n: run only episodes with index % n == i (for batch schedulers)");
  cmd->add_flag("--whole-tasks", o->whole_tasks,
                "Every task's moves one after another in one simulator (the board carried over), for each of the 9 "
                "instruction sets; per-move error, drift and fallen blocks (tasks.json, summary.json)")
      ->excludes("--images");
  cmd->callback([o] {
    if (!o->whole_tasks) return RunSimulate(*o);
    if (o->shard != "0/1" || !o->regions.empty() || !o->advisor.empty())
      throw std::invalid_argument("--whole-tasks takes no --shard, --regions or --advisor");
    WholeTaskOptions w;
    w.models = o->models;
    w.protocol = o->protocol;
    w.split = o->split;
    w.data = o->data;
    w.out = o->out;
    w.no_follow = o->no_follow;
    w.jobs = o->jobs;
    SimulateWholeTasks(w);
  });

  auto* merge = app->add_subcommand("merge", "Join the output directories of simulate shards");
  auto m = std::make_shared<MergeOpts>();
  merge->add_option("shards", m->shards, "Shard output directories")->required();
  merge->add_option("--out", m->out, "Merged output directory")->required();
  merge->add_flag("--allow-partial", m->allow_partial, "Merge even when episodes are missing (with a warning)");
  merge->callback([m] { RunMerge(*m); });
}

}  // namespace blocks::tools
