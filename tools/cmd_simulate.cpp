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

#include "blocks/learn/model_io.h"
#include "blocks/render/plot.h"
#include "blocks/sim/simulator.h"
#include "commands.h"
#include "convert.h"
#include "episode.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::atomic<bool> g_interrupted{false};
extern "C" void OnSigint(int) { g_interrupted = true; }

struct SimulateOpts {
  std::string models, split = "test", protocol = "none", out, data, shard = "0/1";
  bool images = false;
  bool no_follow = false;
  int jobs = 1;
};


// Reads complete JSON lines; a torn last line (an interrupted write) is cut off the file.
std::vector<json> ReadEpisodes(const fs::path& file, bool repair) {
  std::vector<json> out;
  if (!fs::exists(file)) return out;
  std::ifstream in(file, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  size_t pos = 0, good = 0;
  int line = 0;
  while (pos < text.size()) {
    const size_t end = text.find('\n', pos);
    ++line;
    if (end == std::string::npos) break;  // torn line
    try {
      out.push_back(json::parse(text.substr(pos, end - pos)));
    } catch (const json::exception& e) {
      throw std::runtime_error(file.string() + ":" + std::to_string(line) + ": not an episode record: " + e.what());
    }
    pos = end + 1;
    good = pos;
  }
  if (good < text.size()) {
    if (!repair) throw std::runtime_error(file.string() + ": ends in a torn line (re-run simulate to repair it)");
    fs::resize_file(file, good);
  }
  return out;
}

void WriteSummary(const fs::path& dir, std::vector<json> eps, const json& meta) {
  std::sort(eps.begin(), eps.end(), [](const json& a, const json& b) { return a["index"] < b["index"]; });
  std::vector<double> ms, mt, pg, pp, other;
  int fallen = 0, right_block = 0, clamped = 0, target_advised = 0, rest_in_region = 0;
  for (const auto& e : eps) {
    if (e["physics"].contains("rest_in_advised_quadrant")) {
      ++target_advised;
      rest_in_region += e["physics"]["rest_in_advised_quadrant"].get<bool>();
    }
    ms.push_back(e["model_error"]["source"]);
    mt.push_back(e["model_error"]["target"]);
    pg.push_back(e["physics"]["placement_error_vs_gold"]);
    pp.push_back(e["physics"]["placement_error_vs_prediction"]);
    other.push_back(e["physics"]["max_other_displacement"]);
    fallen += e["physics"]["fallen"].get<int>();
    right_block += e["physics"]["grasped_block"] == e["gold_block"];
    clamped += e["physics"]["target_clamped"].get<bool>();
  }
  auto summ = [](const std::vector<double>& v) {
    const auto s = learn::Summarize(v);
    return json{{"median", s.median}, {"mean", s.mean}};
  };
  json s = meta;
  s["episodes"] = eps.size();
  s["model_error"] = {{"source", summ(ms)}, {"target", summ(mt)}};
  s["placement_error_vs_gold"] = summ(pg);
  s["placement_error_vs_prediction"] = summ(pp);
  s["max_other_displacement"] = summ(other);
  s["blocks_fallen"] = fallen;
  s["grasped_gold_block"] = right_block;
  s["targets_clamped"] = clamped;
  s["target_advice_given"] = target_advised;
  s["rest_in_advised_quadrant"] = rest_in_region;
  learn::WriteFileAtomic(dir / "summary.json", s.dump(2) + "\n");
  const render::Image plot = render::PlotCdf({{"model target error", mt, {0.12f, 0.47f, 0.71f}},
                                              {"model source error", ms, {1.0f, 0.5f, 0.05f}},
                                              {"physical placement vs gold", pg, {0.84f, 0.15f, 0.16f}}},
                                             "error (block lengths)", 10.0);
  render::WritePng(dir / "error_cdf.png", plot, {{"Title", "error CDF"}});
  std::printf("%zu episodes: model error source %.2f / %.2f, target %.2f / %.2f (median / mean); physical placement vs "
              "gold %.2f / %.2f, vs prediction %.2f / %.2f; gold block grasped %d; %d block(s) fell\n",
              eps.size(), s["model_error"]["source"]["median"].get<double>(), s["model_error"]["source"]["mean"].get<double>(),
              s["model_error"]["target"]["median"].get<double>(), s["model_error"]["target"]["mean"].get<double>(),
              s["placement_error_vs_gold"]["median"].get<double>(), s["placement_error_vs_gold"]["mean"].get<double>(),
              s["placement_error_vs_prediction"]["median"].get<double>(),
              s["placement_error_vs_prediction"]["mean"].get<double>(), right_block, fallen);
  if (target_advised > 0)
    std::printf("target advice given in %d episodes (%s): the block came to rest inside the advised quadrant in %d\n",
                target_advised, meta.value("follow", false) ? "followed" : "not followed", rest_in_region);
  std::printf("wrote %s/summary.json and %s/error_cdf.png\n", dir.c_str(), dir.c_str());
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
  const ModelPair models = LoadModelPair(o.models);
  const AdviceContext advice = LoadAdvice(models);
  if (o.protocol == "M5" && !advice.setup)
    throw std::invalid_argument(o.models + ": --protocol M5 needs advice models (train advice --protocol M5)");
  const learn::Split split = learn::LoadSplit(ResolveData(o.data), o.split);
  fs::create_directories(o.out);
  if (!fs::is_directory(o.out)) throw std::runtime_error(o.out + ": cannot create output directory");
  const json meta = {{"models", fs::absolute(o.models).lexically_normal().string()}, {"split", o.split},
                     {"protocol", o.protocol}, {"shard", o.shard}, {"images", o.images},
                     {"follow", o.protocol == "M5" && !o.no_follow}};
  const fs::path meta_file = fs::path(o.out) / "run.json";
  if (fs::exists(meta_file)) {
    std::ifstream in(meta_file);
    const json old = json::parse(in);
    if (old != meta)
      throw std::runtime_error(o.out + " holds another run (" + old.dump() + "); use a fresh --out directory");
  } else {
    learn::WriteFileAtomic(meta_file, meta.dump(2) + "\n");
  }
  const fs::path lines = fs::path(o.out) / "episodes.jsonl";
  std::vector<json> done = ReadEpisodes(lines, true);
  std::set<int> have;
  for (const auto& e : done) have.insert(e["index"].get<int>());

  // Predictions for the whole split at once (batched), with the protocol's advice.
  std::vector<const learn::Example*> exs;
  for (const auto& ex : split.examples) exs.push_back(&ex);
  Eigen::Matrix3Xd ps, pt;
  std::vector<std::string> as(exs.size()), at(exs.size());
  // Following needs the restrictive grounding model (M5 has it; M4 does not).
  const learn::GroundingModel* follow = o.protocol == "M5" && !o.no_follow ? advice.setup->grounding() : nullptr;
  if (o.protocol == "M5") {
    auto rs = learn::EvaluateWithAdvice(models.source, *advice.setup, split, learn::AdviceMode::kWhenWrong, 1, follow);
    auto rt = learn::EvaluateWithAdvice(models.target, *advice.setup, split, learn::AdviceMode::kWhenWrong, 2, follow);
    ps = rs.predictions;
    pt = rt.predictions;
    as = rs.advice;
    at = rt.advice;
  } else {
    ps = learn::BaselinePredictor(models.source).Predict(exs);
    pt = learn::BaselinePredictor(models.target).Predict(exs);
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
      json rec;
      try {
        const Eigen::Vector3d src = ps.col(i), tgt = pt.col(i);
        sim::Simulator s(sim::WorldModel{}, ToSimPositions(ex.world));
        s.Settle();
        const sim::WorldState before = s.State();
        // Followed target advice: put the block down at a stable spot inside the region (as
        // `blocks episode` does; see StablePlacementInAdvice).
        Eigen::Vector3d place = tgt;
        const std::string& target_advice = at[static_cast<size_t>(i)];
        const bool place_in_region = follow != nullptr && !target_advice.empty();
        if (place_in_region) {
          const auto found = StablePlacementInAdvice(s, s.ChooseSourceBlock(ToSim(src)), tgt, *follow, target_advice);
          if (found) place = *found;
        }
        const sim::MoveResult m = s.ExecuteMove({ToSim(src), ToSim(place)});
        const Eigen::Vector3d rest = FromSim(m.rest_position);
        rec = {{"index", i}, {"task", ex.task}, {"move", ex.move}, {"instruction", ex.instruction},
               {"protocol", o.protocol}, {"advice", {{"source", as[static_cast<size_t>(i)]}, {"target", at[static_cast<size_t>(i)]}}},
               {"prediction", {{"source", JsonPoint(src)}, {"target", JsonPoint(tgt)}}},
               {"gold", {{"source", JsonPoint(ex.source)}, {"target", JsonPoint(ex.target)}}}, {"gold_block", ex.moved_block},
               {"model_error", {{"source", learn::BlockDistance(src, ex.source)}, {"target", learn::BlockDistance(tgt, ex.target)}}},
               {"physics", {{"grasped_block", m.moved_block}, {"rest_position", JsonPoint(rest)},
                            {"placement_error_vs_gold", learn::BlockDistance(rest, ex.target)},
                            {"placement_error_vs_prediction", learn::BlockDistance(rest, tgt)},
                            {"max_other_displacement", m.max_other_displacement / learn::kBlockSide},
                            {"fallen", m.fallen}, {"target_clamped", m.target_clamped}, {"settled", m.settled},
                            {"sim_seconds", m.sim_seconds}, {"wall_seconds", m.wall_seconds}}}};
        if (place_in_region) rec["physics"]["placement"] = JsonPoint(place);
        if (!target_advice.empty()) {
          // The table's quadrant (signs of x and z): the table reaches past the corpus's board.
          rec["physics"]["rest_in_advised_quadrant"] = learn::QuadrantOf(rest) == learn::QuadrantOf(ex.target);
        }
        if (renderer) {
          const fs::path d = fs::path(o.out) / "images";
          fs::create_directories(d);
          const std::string adv = at[static_cast<size_t>(i)].empty() ? as[static_cast<size_t>(i)] : at[static_cast<size_t>(i)];
          const std::vector<std::string> cap = {ex.instruction, adv.empty() ? "" : "advice: " + adv};
          const render::RenderOptions ro;
          const auto a = renderer->Render(EpisodeScene(s.model(), before, m.moved_block, src, tgt, ex.source, ex.target,
                                                       advice.grounding.get(), adv, cap), ro);
          const auto b = renderer->Render(EpisodeScene(s.model(), s.State(), m.moved_block, src, tgt, ex.source, ex.target,
                                                       advice.grounding.get(), adv, cap), ro);
          const fs::path img = d / ("episode_" + std::to_string(i) + ".png");
          render::WritePng(img, render::SideBySide({a, b}), {{"Instruction", ex.instruction}, {"Advice", adv}});
          rec["images"] = {img.string()};
        }
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mu);
        error = "episode " + std::to_string(i) + ": " + e.what();
        g_interrupted = true;
        break;
      }
      const std::string line = rec.dump() + "\n";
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
  WriteSummary(o.out, done, m);
}

struct MergeOpts {
  std::vector<std::string> shards;
  std::string out;
};

void RunMerge(const MergeOpts& o) {
  std::map<int, json> by_index;
  json meta;
  for (const auto& d : o.shards) {
    for (auto& e : ReadEpisodes(fs::path(d) / "episodes.jsonl", false)) {
      const int i = e["index"].get<int>();
      auto it = by_index.find(i);
      if (it != by_index.end() && it->second["prediction"] != e["prediction"])
        throw std::runtime_error(d + ": episode " + std::to_string(i) + " differs from another shard's");
      by_index[i] = std::move(e);
    }
    std::ifstream in(fs::path(d) / "run.json");
    if (!in) throw std::runtime_error(d + ": no run.json (not a simulate output directory)");
    json m = json::parse(in);
    m.erase("shard");
    if (!meta.is_null() && m != meta) throw std::runtime_error(d + ": a run of other models, split or protocol");
    meta = m;
  }
  fs::create_directories(o.out);
  std::string all;
  std::vector<json> eps;
  for (auto& [i, e] : by_index) {
    all += e.dump() + "\n";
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
  cmd->add_option("--protocol", o->protocol, "none, or M5 (advice where the prediction is in the wrong quadrant)")
      ->check(CLI::IsMember({"none", "M5"}));
  cmd->add_option("--out", o->out, "Output directory (resumes an interrupted run)")->required();
  cmd->add_option("--data", o->data, "Data directory");
  cmd->add_flag("--images", o->images, "Also render images/episode_N.png");
  cmd->add_flag("--no-follow", o->no_follow, "M5: use the network's advised predictions as they are (no FollowRestrictiveAdvice)");
  cmd->add_option("--jobs", o->jobs, "Parallel episodes")->check(CLI::Range(1, 64));
  cmd->add_option("--shard", o->shard, "i/n: run only episodes with index % n == i (for batch schedulers)");
  cmd->callback([o] { RunSimulate(*o); });

  auto* merge = app->add_subcommand("merge", "Join the output directories of simulate shards");
  auto m = std::make_shared<MergeOpts>();
  merge->add_option("shards", m->shards, "Shard output directories")->required();
  merge->add_option("--out", m->out, "Merged output directory")->required();
  merge->callback([m] { RunMerge(*m); });
}

}  // namespace blocks::tools
