#include "experiments/episode_batch.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <mutex>
#include <set>
#include <thread>

#include "blocks/learn/model_io.h"
#include "blocks/render/plot.h"
#include "common/files.h"
#include "common/progress.h"
#include "media/episode_images.h"
#include "experiments/episode_log.h"
#include "experiments/physics_rows.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::atomic<bool> g_interrupted{false};
extern "C" void OnSigint(int) { g_interrupted = true; }

}  // namespace

bool SameRun(const json& a, const json& b) {
  if (a == b) return true;
  if (!a.is_object() || !b.is_object() || !a.contains("model_fingerprints") || a["model_fingerprints"] != b.value("model_fingerprints", json()))
    return false;
  json x = a, y = b;
  for (const char* path : {"models", "regions", "advisor"}) {
    x.erase(path);
    y.erase(path);
  }
  return x == y;
}

std::string DescribeRun(const json& id) {
  if (!id.is_object()) return "an unreadable run";
  const std::string command =
      id.contains("command") && id["command"].is_string() ? id["command"].get<std::string>() : id.contains("predictions") ? "score --physics" : "simulate";
  std::string what;
  for (const char* key : {"models", "predictions", "split", "protocol", "shard"})
    if (id.contains(key) && id[key].is_string()) what += std::string(what.empty() ? "" : ", ") + key + " " + id[key].get<std::string>();
  return "a " + command + " run (" + what + ")";
}

json ClaimRunFolder(const fs::path& out, const json& identity, const std::string& command, const std::vector<std::string>& own_files) {
  const fs::path meta_file = out / "run.json";
  if (fs::exists(meta_file)) {
    const json old = ReadJsonFile(meta_file, "a run description");
    if (SameRun(old, identity)) {
      if (old != identity)
        std::printf("%s: the same models (every fingerprint equal) at another path; resuming the run of %s\n", out.c_str(),
                    old.value("models", std::string("?")).c_str());
      return old;
    }
    std::string differs;
    for (const auto& [key, value] : identity.items())
      if (!old.contains(key) || old[key] != value) differs += (differs.empty() ? "" : ", ") + key;
    for (const auto& [key, value] : old.items())
      if (!identity.contains(key)) differs += (differs.empty() ? "" : ", ") + key;
    throw std::runtime_error(out.string() + " holds another run: " + DescribeRun(old) + "; this one is " + DescribeRun(identity) +
                             " (run.json differs in " + differs + ": " + old.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + " vs " + identity.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) +
                             "); use a fresh --out directory");
  }
  // No run.json: files of another run (an older version's, another command's) are not mixed with ours.
  std::string foreign;
  for (const char* f : {"episodes.jsonl", "summary.json", "tasks.json", "score.json"})
    if (fs::exists(out / f) && std::find(own_files.begin(), own_files.end(), f) == own_files.end())
      foreign += std::string(foreign.empty() ? "" : ", ") + f;
  if (foreign == "episodes.jsonl")  // (the first round's message, which the tests hold)
    throw std::runtime_error((out / "episodes.jsonl").string() + " was not written by " + command +
                             " (no run.json beside it); use a fresh --out directory");
  if (!foreign.empty())
    throw std::runtime_error(out.string() + " holds another run's files (" + foreign + ") and no run.json saying whose; " + command +
                             " writes into a folder of its own: use a fresh --out directory");
  learn::WriteFileAtomic(meta_file, identity.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  return identity;
}

agent::RunSummary WriteSummary(const fs::path& dir, std::vector<agent::MoveRecord> eps, const json& meta, const fs::path& shown) {
  std::sort(eps.begin(), eps.end(), [](const auto& a, const auto& b) { return a.index < b.index; });
  const agent::RunSummary sum = agent::Summarize(eps);
  json s = meta;
  s.update(agent::ToJson(sum));
  // Per instruction too, so that `compare` pairs two runs' placement and success.
  s.update(EpisodeErrorFileJson(eps, SummaryModelLabel(meta)));
  learn::WriteFileAtomic(dir / "summary.json", s.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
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
  std::printf("after the moves: %d block(s) tilted more than 10 degrees, %d resting on two supports (%d episodes with either)%s\n",
              sum.blocks_tilted, sum.blocks_on_two_supports, sum.episodes_unsteady,
              sum.unsteady_not_recorded > 0 ? (" ; " + std::to_string(sum.unsteady_not_recorded) + " episodes recorded before these were").c_str() : "");
  std::printf("%s\n", FormatSuccessLine(sum).c_str());
  if (sum.target_advice_given > 0)
    std::printf("target advice given in %d episodes (%s): the block came to rest inside the advised region in %d\n",
                sum.target_advice_given, meta.value("follow", false) ? "followed" : "not followed", sum.rest_in_advised_region);
  const fs::path named = shown.empty() ? dir : shown;
  std::printf("wrote %s/summary.json and %s/error_cdf.png\n", named.c_str(), named.c_str());
  return sum;
}

agent::RunSummary RunEpisodeBatch(const EpisodeBatch& b) {
  const learn::Split& split = *b.split;
  // One run per folder: a second one would write every episode again.
  const DirectoryLock folder_lock(b.out);
  const fs::path lines = b.out / "episodes.jsonl";
  // score --physics writes score.json itself (after this batch); a plain score's is replaced by it.
  const json identity = ClaimRunFolder(b.out, b.identity, b.command,
                                       b.command == "simulate" ? std::vector<std::string>{} : std::vector<std::string>{"score.json"});
  std::vector<agent::MoveRecord> done = ReadEpisodeLog(lines, true);
  // The summary is computed from these lines: each must be one of this run's episodes, once.
  const std::set<int> wanted(b.indices.begin(), b.indices.end());
  std::set<int> have;
  for (size_t k = 0; k < done.size(); ++k) {
    const int i = done[k].index;
    const std::string where = lines.string() + ":" + std::to_string(k + 1);
    if (!wanted.count(i))
      throw std::runtime_error(where + ": episode " + std::to_string(i) + " is not one of this run's " +
                               std::to_string(wanted.size()) + " episodes; the log was changed by hand or by another program");
    if (!have.insert(i).second)
      throw std::runtime_error(where + ": episode " + std::to_string(i) + " is in the log twice; the log was changed by hand "
                               "or by another program");
  }
  std::vector<int> todo;
  for (const int i : b.indices)
    if (!have.count(i)) todo.push_back(i);
  if (b.before_running) b.before_running();
  const int total = static_cast<int>(b.indices.size());
  std::printf("%d episodes, %zu already done, %zu to run with %d job(s)\n", total, have.size(), todo.size(), b.jobs);
  const int fd = ::open(lines.c_str(), O_WRONLY | O_APPEND | O_CREAT, 0644);
  if (fd < 0) throw std::runtime_error(lines.string() + ": cannot open for writing");
  g_interrupted = false;
  auto old_handler = std::signal(SIGINT, OnSigint);
  std::mutex mu;
  std::atomic<size_t> next{0};
  int finished = 0;
  std::string error;
  const auto t0 = std::chrono::steady_clock::now();
  ProgressLine progress(stderr, "episodes", static_cast<int>(todo.size()));
  auto worker = [&] {
    std::unique_ptr<render::Renderer> renderer;
    if (b.images) renderer = std::make_unique<render::Renderer>();
    for (size_t k = next++; k < todo.size() && !g_interrupted; k = next++) {
      const int i = todo[k];
      const learn::Example& ex = split.examples[static_cast<size_t>(i)];
      agent::MoveRecord rec;
      try {
        agent::MoveContext c = agent::ContextOf(ex, split.name, i);
        c.models = b.models;
        c.protocol = b.protocol;
        agent::EpisodeResult e = agent::RunEpisode(ex.world, b.plans[static_cast<size_t>(i)], c,
                                                   b.animate ? agent::Frames::kAnimate : agent::Frames::kNone);
        if (renderer) {
          const fs::path d = b.out / "images";
          fs::create_directories(d);
          const EpisodeImages im = RenderEpisode(*renderer, e, render::RenderOptions{});
          const fs::path img = d / ("episode_" + std::to_string(i) + ".png");
          render::WritePng(img, im.Sheet(), im.text);
          e.record.images = {img.string()};
          if (b.animate) {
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
      const std::string line = agent::ToJson(rec).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
      std::lock_guard<std::mutex> lock(mu);
      // One write() per line: a crash leaves at most one torn line, which resume cuts off.
      if (::write(fd, line.data(), line.size()) != static_cast<ssize_t>(line.size())) {
        error = lines.string() + ": write failed";
        g_interrupted = true;
        break;
      }
      done.push_back(std::move(rec));
      progress.Update(++finished);
    }
  };
  std::vector<std::thread> threads;
  for (int j = 1; j < b.jobs; ++j) threads.emplace_back(worker);
  worker();
  for (auto& t : threads) t.join();
  ::fsync(fd);
  ::close(fd);
  std::signal(SIGINT, old_handler);
  const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  progress.Finish();
  if (!error.empty()) throw std::runtime_error(error + " (completed episodes are kept; re-run to resume)");
  if (g_interrupted) {
    std::printf("interrupted: %zu of %d episodes are in %s; run the same command to resume\n", done.size(), total,
                lines.c_str());
    throw std::runtime_error("interrupted");
  }
  std::printf("ran %d episodes in %.2f s (%.1f episodes/s)\n", finished, el, finished / std::max(el, 1e-9));
  json m = identity;
  m["episodes_per_s_last_run"] = finished / std::max(el, 1e-9);
  return WriteSummary(b.out, done, m);
}

}  // namespace blocks::tools
