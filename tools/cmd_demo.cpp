// `blocks demo`: the main job. Finds the data, trains (or reuses) a baseline, evaluates it.
#include <cstdio>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "blocks/learn/model_io.h"
#include "blocks/sim/simulator.h"
#include "convert.h"
#include "blocks/learn/train.h"
#include "cli_util.h"
#include "commands.h"

namespace blocks::tools {

namespace {

struct DemoOptions {
  std::string data;
  std::string out = "out/demo";
  std::string cache = "out/models/demo-baseline";
  int epochs = 60;
  int threads = 2;
  int episodes = 6;
};

// Predicted moves of a few test instructions executed in physics.
void RunEpisodes(const DemoOptions& o, const ModelPair& models, const learn::Split& test) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(o.out, ec);
  const learn::BaselinePredictor ps(models.source), pt(models.target);
  nlohmann::json rows = nlohmann::json::array();
  std::printf("\nphysics episodes (first instruction of the first %d test moves; errors in block lengths):\n", o.episodes);
  std::printf("%-4s %-60s %7s %7s %9s %9s %5s\n", "#", "instruction", "src err", "tgt err", "rest-pred", "rest-gold", "fell");
  for (int i = 0; i < o.episodes && i < static_cast<int>(test.moves.size()); ++i) {
    const learn::Example& ex = test.examples[static_cast<size_t>(test.moves[static_cast<size_t>(i)].first)];
    const Eigen::Vector3d src = ps.Predict(ex.world, ex.instruction);
    const Eigen::Vector3d tgt = pt.Predict(ex.world, ex.instruction);
    sim::Simulator s(sim::WorldModel{}, ToSimPositions(ex.world));
    s.Settle();
    const sim::MoveResult m = s.ExecuteMove({ToSim(src), ToSim(tgt)});
    const double rest_pred = sim::Distance(m.rest_position, ToSim(tgt)) / learn::kBlockSide;
    const double rest_gold = sim::Distance(m.rest_position, ToSim(ex.target)) / learn::kBlockSide;
    std::string text = ex.instruction.substr(0, 60);
    std::printf("%-4d %-60s %7.2f %7.2f %9.2f %9.2f %5d%s\n", i, text.c_str(), learn::BlockDistance(src, ex.source),
                learn::BlockDistance(tgt, ex.target), rest_pred, rest_gold, m.fallen, m.target_clamped ? " (clamped)" : "");
    rows.push_back({{"instruction", ex.instruction}, {"task", ex.task}, {"move", ex.move},
                    {"predicted_source", {src.x(), src.y(), src.z()}}, {"predicted_target", {tgt.x(), tgt.y(), tgt.z()}},
                    {"source_error", learn::BlockDistance(src, ex.source)}, {"target_error", learn::BlockDistance(tgt, ex.target)},
                    {"grasped_block", m.moved_block}, {"gold_block", ex.moved_block},
                    {"rest_position", {m.rest_position.x, m.rest_position.y, m.rest_position.z}},
                    {"placement_error_vs_prediction", rest_pred}, {"placement_error_vs_gold", rest_gold},
                    {"fallen", m.fallen}, {"target_clamped", m.target_clamped}});
  }
  learn::WriteFileAtomic(fs::path(o.out) / "episodes.json", rows.dump(2) + "\n");
  std::printf("wrote %s/episodes.json (images arrive with the renderer, issue 4)\n", o.out.c_str());
}

void RunDemo(const DemoOptions& o) {
  const auto dir = ResolveData(o.data);
  std::printf("data: %s\n", dir.c_str());
  const learn::Split train = learn::LoadSplit(dir, "train");
  const learn::Split dev = learn::LoadSplit(dir, "dev");
  const learn::Split test = learn::LoadSplit(dir, "test");
  namespace fs = std::filesystem;
  const fs::path cache(o.cache);
  if (!(fs::exists(cache / "source.blkm") && fs::exists(cache / "target.blkm") && fs::exists(cache / "train_log.json"))) {
    std::printf("no cached baseline in %s: training one (%d epochs, %d threads; resumable)\n", o.cache.c_str(),
                o.epochs, o.threads);
    learn::TrainConfig cfg;
    cfg.epochs = o.epochs;
    cfg.threads = o.threads;
    learn::TrainBaseline(cfg, train, dev, cache, [](const learn::ProgressEvent& ev) {
      std::printf("\r[%s] epoch %d/%d dev mean %.2f ETA %s   ", ev.predicts.c_str(), ev.record.epoch, ev.epochs,
                  ev.record.dev_mean, FormatDuration(ev.eta_seconds).c_str());
      std::fflush(stdout);
    });
    std::printf("\n");
  } else {
    std::printf("using cached baseline %s\n", o.cache.c_str());
  }
  const ModelPair models = LoadModelPair(cache);
  std::printf("\n%-28s %8s %8s   %8s %8s\n", "Model (error, block lengths)", "Src med", "Src mean", "Tgt med", "Tgt mean");
  for (const char* id : {"M1", "M2"}) {
    const auto r = FindPaperRow(id);
    std::printf("%-28s %8.2f %8.2f   %8.2f %8.2f\n", (std::string(id) + " paper").c_str(), r->source_median,
                r->source_mean, r->target_median, r->target_mean);
  }
  for (const learn::Split* s : {&dev, &test}) {
    const PairScore sc = ScorePair(models, *s);
    std::printf("%-28s %8.2f %8.2f   %8.2f %8.2f\n", ("M2 ours, " + s->name).c_str(), sc.source.median, sc.source.mean,
                sc.target.median, sc.target.mean);
  }
  RunEpisodes(o, models, test);
}

}  // namespace

void RegisterDemo(CLI::App* app) {
  auto* demo = app->add_subcommand("demo", "The main job: data, a cached baseline, evaluation, physics episodes");
  auto o = std::make_shared<DemoOptions>();
  demo->add_option("--data", o->data, "Data directory");
  demo->add_option("--out", o->out, "Output directory");
  demo->add_option("--cache", o->cache, "Model cache directory");
  demo->add_option("--epochs", o->epochs, "Epochs when training the cached baseline")->check(CLI::PositiveNumber);
  demo->add_option("--threads", o->threads, "Threads")->check(CLI::Range(1, 64));
  demo->add_option("--episodes", o->episodes, "Physics episodes to run")->check(CLI::NonNegativeNumber);
  demo->callback([o] { RunDemo(*o); });
}

}  // namespace blocks::tools
