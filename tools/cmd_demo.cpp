// `blocks demo`: the main job. Finds the data, trains (or reuses) a baseline, evaluates it.
#include <cstdio>
#include <filesystem>

#include "blocks/learn/model_io.h"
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
};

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
}

}  // namespace

void RegisterDemo(CLI::App* app) {
  auto* demo = app->add_subcommand("demo", "The main job: data, a cached baseline, evaluation");
  auto o = std::make_shared<DemoOptions>();
  demo->add_option("--data", o->data, "Data directory");
  demo->add_option("--out", o->out, "Output directory");
  demo->add_option("--cache", o->cache, "Model cache directory");
  demo->add_option("--epochs", o->epochs, "Epochs when training the cached baseline")->check(CLI::PositiveNumber);
  demo->add_option("--threads", o->threads, "Threads")->check(CLI::Range(1, 64));
  demo->callback([o] { RunDemo(*o); });
}

}  // namespace blocks::tools
