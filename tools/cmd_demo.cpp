// `blocks demo`: the main job. Finds the data, trains (or reuses) quick baseline and advice models,
// evaluates them, and runs a few test episodes with and without advice through physics and the
// renderer, writing their images to out/demo/.
#include <algorithm>
#include <cstdio>
#include <filesystem>

#include "blocks/learn/grounding.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/train.h"
#include "cli_util.h"
#include "commands.h"
#include "episode.h"

namespace blocks::tools {

namespace fs = std::filesystem;

namespace {

struct DemoOptions {
  std::string data;
  std::string out = "out/demo";
  std::string cache = "out/models";
  int baseline_epochs = 40;
  int advice_epochs = 30;
  int grounding_steps = 6000;
  int threads = 2;
  int episodes = 4;
};

bool Cached(const fs::path& dir) {
  return fs::exists(dir / "source.blkm") && fs::exists(dir / "target.blkm") && fs::exists(dir / "train_log.json");
}

void Progress(const learn::ProgressEvent& ev) {
  std::printf("\r  [%s] epoch %d/%d dev mean %.2f ETA %s   ", ev.predicts.c_str(), ev.record.epoch, ev.epochs,
              ev.record.dev_mean, FormatDuration(ev.eta_seconds).c_str());
  std::fflush(stdout);
}

void RunDemo(const DemoOptions& o) {
  const auto dir = ResolveData(o.data);
  std::printf("data: %s\n", dir.c_str());
  const learn::Split train = learn::LoadSplit(dir, "train");
  const learn::Split dev = learn::LoadSplit(dir, "dev");
  const learn::Split test = learn::LoadSplit(dir, "test");
  const fs::path base_dir = fs::path(o.cache) / "demo-baseline";
  const fs::path m5_dir = fs::path(o.cache) / "demo-m5";
  if (!Cached(base_dir)) {
    std::printf("training a quick baseline (M2, %d epochs, %d threads; resumable) into %s\n", o.baseline_epochs,
                o.threads, base_dir.c_str());
    learn::TrainConfig cfg;
    cfg.epochs = o.baseline_epochs;
    cfg.threads = o.threads;
    learn::TrainBaseline(cfg, train, dev, base_dir, Progress);
    std::printf("\n");
  }
  if (!Cached(m5_dir)) {
    fs::create_directories(m5_dir);
    const fs::path gpath = m5_dir / "restrictive.blkm";
    learn::GroundingModel g;
    if (fs::exists(gpath)) {
      g = learn::LoadGroundingModel(gpath);
    } else {
      std::printf("pre-training the restrictive grounding model (%d steps)\n", o.grounding_steps);
      learn::GroundingTrainConfig gc;
      gc.steps = o.grounding_steps;
      gc.coordinate_scale = 200;
      gc.final_lr_fraction = 0.05;
      g = learn::TrainGrounding(learn::GroundingKind::kRestrictive, gc, [&](int64_t step, double, double acc) {
        std::printf("\r  step %lld/%d batch accuracy %.3f   ", static_cast<long long>(step), gc.steps, acc);
        std::fflush(stdout);
      });
      learn::SaveGroundingModel(gpath, g);
      std::printf("\n");
    }
    std::printf("training a quick advice model (M5, %d epochs) into %s\n", o.advice_epochs, m5_dir.c_str());
    const learn::AdviceSetup setup(learn::AdviceProtocol::kM5, &g);
    learn::TrainConfig cfg;
    cfg.name = "M5";
    cfg.epochs = o.advice_epochs;
    cfg.threads = o.threads;
    cfg.advice = &setup;
    learn::TrainBaseline(cfg, train, dev, m5_dir, Progress);
    std::printf("\n");
  }
  const ModelPair base = LoadModelPair(base_dir);
  const ModelPair m5 = LoadModelPair(m5_dir);
  const AdviceContext none, advice = LoadAdvice(m5);

  std::printf("\ntest split (720 instructions), error in block lengths; quick demo models (full runs: docs/RESULTS.md)\n");
  std::printf("%-36s %8s %8s   %8s %8s\n", "model", "src med", "src mean", "tgt med", "tgt mean");
  for (const char* id : {"M1", "M2", "M5"}) {
    const auto r = FindPaperRow(id);
    std::printf("%-36s %8.2f %8.2f   %8.2f %8.2f\n", (std::string(id) + " (paper)").c_str(), r->source_median,
                r->source_mean, r->target_median, r->target_mean);
  }
  const PairScore sb = ScorePair(base, test);
  std::printf("%-36s %8.2f %8.2f   %8.2f %8.2f\n", "M2 ours (demo)", sb.source.median, sb.source.mean, sb.target.median,
              sb.target.mean);
  // One evaluation gives the network's advised predictions and the agent that follows its advice
  // (learn::FollowRestrictiveAdvice), as the episodes below run.
  const auto rs = learn::EvaluateWithAdvice(m5.source, *advice.setup, test, learn::AdviceMode::kWhenWrong, 1, advice.grounding.get());
  const auto rt = learn::EvaluateWithAdvice(m5.target, *advice.setup, test, learn::AdviceMode::kWhenWrong, 2, advice.grounding.get());
  std::printf("%-36s %8.2f %8.2f   %8.2f %8.2f\n", "M5 ours (demo), no advice", rs.without.median, rs.without.mean,
              rt.without.median, rt.without.mean);
  std::printf("%-36s %8.2f %8.2f   %8.2f %8.2f   (advised %d / %d)\n", "M5 ours (demo), advice when wrong",
              rs.network.median, rs.network.mean, rt.network.median, rt.network.mean, rs.advised, rt.advised);
  std::printf("%-36s %8.2f %8.2f   %8.2f %8.2f   (inside the advised quadrant %.0f%% / %.0f%%, network alone %.0f%% / %.0f%%)\n",
              "M5+follow ours (demo), when wrong", rs.error.median, rs.error.mean, rt.error.median, rt.error.mean,
              100 * rs.inside_rate(), 100 * rt.inside_rate(), 100 * rs.inside_network_rate(), 100 * rt.inside_network_rate());

  // Episodes: the first instruction of the first few test moves, with and without advice.
  render::Renderer renderer;
  const render::RenderOptions ro;
  std::printf("\nphysics episodes (images in %s/):\n", o.out.c_str());
  std::printf("%-22s %-18s %8s %8s %10s %6s\n", "episode", "models", "src err", "tgt err", "rest-gold", "fell");
  learn::Rng rng(7);
  for (int i = 0; i < o.episodes && i < static_cast<int>(test.moves.size()); ++i) {
    const learn::Example& ex = test.examples[static_cast<size_t>(test.moves[static_cast<size_t>(i)].first)];
    EpisodeInput in;
    in.world = ex.world;
    in.instruction = ex.instruction;
    in.gold_source = ex.source;
    in.gold_target = ex.target;
    // A held-out paraphrase that names the target (some paraphrases say "the block's region").
    std::string correct;
    do {
      correct = learn::RestrictiveSentence(learn::QuadrantOf(ex.target), learn::AdviceSubject::kTarget,
                                           learn::SentenceSet::kTest, &rng);
    } while (AdviceIsAboutSource(correct));
    struct Run {
      const char* label;
      const ModelPair* models;
      const AdviceContext* advice;
      std::string text;
    };
    for (const Run& r : {Run{"M2", &base, &none, ""}, Run{"M5", &m5, &advice, ""}, Run{"M5+advice", &m5, &advice, correct}}) {
      in.advice = r.text;
      in.name = "test move " + std::to_string(i) + " " + r.label;
      const fs::path d = fs::path(o.out) / ("move" + std::to_string(i) + "_" + r.label);
      fs::create_directories(d);
      const auto rec = RunEpisode(*r.models, *r.advice, in, &renderer, ro, d).record;
      std::printf("%-22s %-18s %8.2f %8.2f %10.2f %6d\n", d.filename().c_str(), r.label,
                  rec["model_error"]["source"].get<double>(), rec["model_error"]["target"].get<double>(),
                  rec["physics"]["placement_error_vs_gold"].get<double>(), rec["physics"]["fallen"].get<int>());
    }
    std::printf("  instruction: %s\n  advice given to M5+advice: %s\n", ex.instruction.c_str(), correct.c_str());
  }
  std::printf("\nimages: %s/move*/episode.png (before | after; x = predicted source, o = predicted target, squares = gold, blue = advice region)\n",
              o.out.c_str());
}

}  // namespace

void RegisterDemo(CLI::App* app) {
  auto* demo = app->add_subcommand("demo", "The main job: data, cached quick models, evaluation, physics episodes with images");
  auto o = std::make_shared<DemoOptions>();
  demo->add_option("--data", o->data, "Data directory");
  demo->add_option("--out", o->out, "Output directory for episode images");
  demo->add_option("--cache", o->cache, "Model cache directory");
  demo->add_option("--baseline-epochs", o->baseline_epochs, "Epochs of the quick baseline")->check(CLI::PositiveNumber);
  demo->add_option("--advice-epochs", o->advice_epochs, "Epochs of the quick M5 model")->check(CLI::PositiveNumber);
  demo->add_option("--grounding-steps", o->grounding_steps, "Steps of the quick grounding model")->check(CLI::PositiveNumber);
  demo->add_option("--threads", o->threads, "Threads")->check(CLI::Range(1, 64));
  demo->add_option("--episodes", o->episodes, "Test moves to run as episodes")->check(CLI::NonNegativeNumber);
  demo->callback([o] { RunDemo(*o); });
}

}  // namespace blocks::tools
