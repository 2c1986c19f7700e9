// `blocks demo`: the main job. Finds the data, trains (or reuses) quick baseline and advice models,
// evaluates them, and runs a few test episodes with and without advice through physics and the
// renderer, writing their images to out/demo/.
#include <algorithm>
#include <stdexcept>
#include <string>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "blocks/agent/episode.h"
#include "blocks/agent/evaluate.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/train.h"
#include "common/util.h"
#include "experiments/paper_rows.h"
#include "experiments/test_ledger.h"
#include "cli/commands.h"
#include "media/episode_images.h"
#include "experiments/quick_models.h"
#include "experiments/recipes.h"

namespace blocks::tools {

namespace fs = std::filesystem;

namespace {

struct DemoOptions {
  std::string data;
  std::string out = "out/demo";
  std::string cache = "out/models";
  // The registry's quick recipes (experiments/recipes.h).
  int baseline_epochs = Recipe(Family::kM2, Scale::kQuick, {}).config.epochs;
  int advice_epochs = Recipe(Family::kM5, Scale::kQuick, {}).config.epochs;
  int auto_epochs = Recipe(Family::kAuto, Scale::kQuick, {}).config.epochs;
  int grounding_steps = GroundingRecipe(GroundingFamily::kQuadrants, Scale::kQuick).steps;
  int threads = 2;
  int episodes = 4;
};

void RunDemo(const DemoOptions& o) {
  const auto dir = ResolveData(o.data);
  std::printf("data: %s\n", dir.c_str());
  const Splits data{learn::LoadSplit(dir, "train"), learn::LoadSplit(dir, "dev")};
  const learn::Split test = learn::LoadSplit(dir, "test");
  learn::CheckSplitsShareNoTask({&data.train, &data.dev, &test});
  QuickModelOptions q;
  q.cache = o.cache;
  q.baseline_epochs = o.baseline_epochs;
  q.advice_epochs = o.advice_epochs;
  q.auto_epochs = o.auto_epochs;
  q.grounding_steps = o.grounding_steps;
  q.threads = o.threads;
  const QuickModels trained = TrainQuickModels(q, data);
  const fs::path &base_dir = trained.baseline, &m5_dir = trained.m5, &auto_dir = trained.no_person;
  agent::LoadOptions lo;
  lo.threads = InteractiveThreads();
  const agent::ModelSet base = agent::ModelSet::Load(base_dir, lo);
  const agent::ModelSet m5 = agent::ModelSet::Load(m5_dir, lo);
  const agent::ModelSet no_person = agent::ModelSet::Load(auto_dir, lo);

  std::printf("\ntest split (720 instructions), error in block lengths; quick demo models (full runs: docs/RESULTS.md)\n");
  std::printf("%-36s %8s %8s   %8s %8s\n", "model", "src med", "src mean", "tgt med", "tgt mean");
  for (const char* id : {"M1", "M2", "M5", "auto"}) {
    std::printf("%s\n", FormatPaperRow(*FindPaperRow(id), 35).c_str());
  }
  const agent::FollowSettings follow;
  const auto bs = agent::EvaluateCoordinate(base.Coordinate(learn::Quantity::kSource), test, nullptr, follow).error;
  const auto bt = agent::EvaluateCoordinate(base.Coordinate(learn::Quantity::kTarget), test, nullptr, follow).error;
  // The figures are shown once the ledger has the demo's line (below).
  std::string shown = StrPrintf("%-36s %8.2f %8.2f   %8.2f %8.2f\n", "M2 ours (demo)", bs.median, bs.mean, bt.median, bt.mean);
  const auto as = agent::EvaluateCoordinate(no_person.Coordinate(learn::Quantity::kSource), test, nullptr, follow).error;
  const auto at = agent::EvaluateCoordinate(no_person.Coordinate(learn::Quantity::kTarget), test, nullptr, follow).error;
  shown += StrPrintf("%-36s %8.2f %8.2f   %8.2f %8.2f\n", "auto ours (demo), no person", as.median, as.mean, at.median, at.mean);
  // One evaluation gives the network's advised predictions and the agent that follows its advice
  // (learn::FollowRestrictiveAdvice), as the episodes below run.
  agent::PairRun run;  // as `eval` and `table` run it (run seed 1)
  run.protocol = agent::Protocol::kRestrictive;
  run.follow = follow;
  const agent::PairEval m5_eval = agent::EvaluatePair(m5, test, run);
  const agent::CoordinateEval& rs = m5_eval.source;
  const agent::CoordinateEval& rt = m5_eval.target;
  shown += StrPrintf("%-36s %8.2f %8.2f   %8.2f %8.2f\n", "M5 ours (demo), no advice", rs.without.median, rs.without.mean,
                     rt.without.median, rt.without.mean);
  shown += StrPrintf("%-36s %8.2f %8.2f   %8.2f %8.2f   (advised %d / %d)\n", "M5 ours (demo), advice when wrong",
                     rs.network.median, rs.network.mean, rt.network.median, rt.network.mean, rs.advised, rt.advised);
  shown += StrPrintf("%-36s %8.2f %8.2f   %8.2f %8.2f   (inside the advised quadrant %.0f%% / %.0f%%, network alone %.0f%% / %.0f%%)\n",
                     "M5+follow ours (demo), when wrong", rs.error.median, rs.error.mean, rt.error.median, rt.error.mean,
                     100 * rs.inside_rate(), 100 * rt.inside_rate(), 100 * rs.inside_network_rate(), 100 * rt.inside_network_rate());

  // The demo read test: on record beside its models, as every evaluation of test is.
  AppendTestLedger({{base_dir, base.Fingerprint()}, {auto_dir, no_person.Fingerprint()}, {m5_dir, m5.Fingerprint()}},
                   nlohmann::json::array({LedgerRow("M2 (demo)", bs, bt), LedgerRow("auto (demo)", as, at),
                                          LedgerRow("M5 (demo), advice when wrong", rs.network, rt.network),
                                          LedgerRow("M5+follow (demo), when wrong", rs.error, rt.error)}));
  std::fputs(shown.c_str(), stdout);

  // Episodes: the first instruction of the first few test moves, with and without advice.
  render::Renderer renderer;
  const render::RenderOptions ro;
  std::printf("\nphysics episodes (images in %s/):\n", o.out.c_str());
  std::printf("%-22s %-18s %8s %8s %10s %6s\n", "episode", "models", "src err", "tgt err", "rest-gold", "fell");
  learn::Rng rng(7);
  for (int i = 0; i < o.episodes && i < static_cast<int>(test.moves.size()); ++i) {
    const int index = test.moves[static_cast<size_t>(i)].first;
    const learn::Example& ex = test.examples[static_cast<size_t>(index)];
    // Correct advice about the target in a held-out paraphrase, as a person would give it.
    agent::GivenAdvice correct;
    correct.text.text = learn::RestrictiveSentence(learn::QuadrantOf(ex.target), learn::Quantity::kTarget,
                                                   learn::SentenceSet::kTest, &rng);
    correct.text.origin = agent::AdviceOrigin::kPerson;
    correct.text.named_region = learn::RegionSet{{learn::RegionOf(learn::QuadrantOf(ex.target))}};
    correct.about = learn::Quantity::kTarget;
    struct Run {
      const char* label;
      const agent::ModelSet* models;
      bool advised;
    };
    for (const Run& r : {Run{"M2", &base, false}, Run{"auto", &no_person, false}, Run{"M5", &m5, false},
                         Run{"M5+advice", &m5, true}}) {
      agent::EpisodeRequest req;
      req.world = ex.world;
      req.context = agent::ContextOf(ex, "test", index);
      req.context.name = "test move " + std::to_string(i) + " " + r.label;
      if (r.advised) req.advice.push_back(correct);
      const fs::path d = fs::path(o.out) / ("move" + std::to_string(i) + "_" + r.label);
      const agent::MoveRecord rec = WriteEpisodeFolder(renderer, agent::RunEpisode(*r.models, req, follow), ro, d);
      std::printf("%-22s %-18s %8.2f %8.2f %10.2f %6d\n", d.filename().c_str(), r.label,
                  rec.ModelError(learn::Quantity::kSource), rec.ModelError(learn::Quantity::kTarget),
                  rec.PlacementErrorVsGold(), rec.physics.fallen);
    }
    std::printf("  instruction: %s\n  advice given to M5+advice: %s\n", ex.instruction.c_str(), correct.text.text.c_str());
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
  demo->add_option("--baseline-epochs", o->baseline_epochs, "Epochs of the quick baseline")->check(PositiveNumber());
  demo->add_option("--advice-epochs", o->advice_epochs, "Epochs of the quick M5 model")->check(PositiveNumber());
  demo->add_option("--auto-epochs", o->auto_epochs, "Epochs of the quick no-person model (auto)")->check(PositiveNumber());
  demo->add_option("--grounding-steps", o->grounding_steps, "Steps of the quick grounding model")->check(PositiveNumber());
  demo->add_option("--threads", o->threads, "Threads")->check(CLI::Range(1, 64));
  demo->add_option("--episodes", o->episodes, "Test moves to run as episodes")->check(NonNegativeNumber());
  demo->callback([o] { RunDemo(*o); });
}

}  // namespace blocks::tools
