// `blocks train grounding`, `blocks ground`, `blocks eval-grounding`.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <memory>
#include <sstream>

#include "blocks/learn/advice_reader.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "cli/commands.h"
#include "experiments/recipes.h"

namespace blocks::tools {

namespace fs = std::filesystem;

namespace {

learn::GroundingKind KindOf(const std::string& s) {
  return s == "restrictive" ? learn::GroundingKind::kRestrictive : learn::GroundingKind::kCorrective;
}

struct TrainGroundingOpts {
  std::string kind = "restrictive";
  std::string recipe, scale = "paper";  // the registry's recipe (experiments/recipes.h), when given
  std::string out;
  learn::GroundingTrainConfig config;
  int eval_points = 100000;
};

void PrintEval(const learn::GroundingModel& m, int n, uint64_t seed) {
  const auto train = learn::EvaluateGrounding(m, learn::SentenceSet::kTrain, n, seed);
  const auto test = learn::EvaluateGrounding(m, learn::SentenceSet::kTest, n, seed + 1);
  const char* what = m.config.kind == learn::GroundingKind::kRestrictive ? "accuracy" : "follow rate";
  std::printf("%s grounding %s on fresh uniform random points: train templates %.4f%% (n=%d), held-out paraphrases %.4f%% (n=%d)\n",
              learn::GroundingKindName(m.config.kind), what, 100 * train.accuracy, train.n, 100 * test.accuracy, test.n);
  if (m.config.centred_squares) {
    const auto sq_train = learn::EvaluateGrounding(m, learn::SentenceSet::kTrain, n, seed + 2, true);
    const auto sq_test = learn::EvaluateGrounding(m, learn::SentenceSet::kTest, n, seed + 3, true);
    std::printf("  input-specific squares alone: train templates %.4f%% (n=%d), held-out paraphrases %.4f%% (n=%d)\n",
                100 * sq_train.accuracy, sq_train.n, 100 * sq_test.accuracy, sq_test.n);
  }
}

void RunTrainGrounding(const TrainGroundingOpts& o) {
  const auto m = TrainGroundingFile(KindOf(o.kind), o.config, learn::ModelDir(o.out).Grounding(KindOf(o.kind)));
  PrintEval(m, o.eval_points, o.config.seed + 1000);
}

struct GroundOpts {
  std::string models;
  std::string advice;
  std::string point;
  std::string kind;
};

Eigen::Vector3d ParsePoint(const std::string& s) {
  Eigen::Vector3d p;
  std::stringstream ss(s);
  char c1 = 0, c2 = 0;
  if (!(ss >> p.x() >> c1 >> p.y() >> c2 >> p.z()) || c1 != ',' || c2 != ',' || !ss.eof() || !p.allFinite())
    throw std::invalid_argument("--point '" + s + "': expected three finite numbers x,y,z in metres");
  // The grounding models know the board; far off it they extrapolate ("move it left" at (5, 0, 5)
  // moved the point right; 1e308 gave NaN).
  if (!learn::InTableBox(p, 0.0)) throw std::invalid_argument("--point '" + s + "': " + learn::OutsideTableBoxMessage(p, 0.0));
  return p;
}

void RunGround(const GroundOpts& o) {
  const Eigen::Vector3d p = ParsePoint(o.point);
  std::unique_ptr<learn::GroundingModel> models[2];  // restrictive, corrective
  for (const char* k : {"restrictive", "corrective"}) {
    const fs::path f = learn::ModelDir(o.models).Grounding(KindOf(k));
    if ((o.kind.empty() || o.kind == k) && fs::exists(f))
      models[std::string(k) == "corrective"] = std::make_unique<learn::GroundingModel>(learn::LoadGroundingModel(f));
  }
  if (!models[0] && !models[1])
    throw std::runtime_error(o.models + ": no " + (o.kind.empty() ? std::string("restrictive.blkm or corrective.blkm") : o.kind + ".blkm"));
  // Read as typed advice is read (the advice reader, then the grounding model of its kind).
  const learn::TypedAdvice t = learn::GroundTypedAdvice(o.advice, models[0].get(), models[1].get());
  const bool corrective = t.reading.kind == learn::ReadingKind::kCorrection;
  const std::string k = corrective ? "corrective" : "restrictive";
  std::printf("read as %s\n", t.reading.Describe().c_str());
  if (t.missing_model)
    throw std::runtime_error(o.models + ": \"" + o.advice + "\" is " + k + " advice and there is no " + k + ".blkm" +
                             (o.kind.empty() ? "" : " (or --kind excludes it)"));
  if (!t.ok()) throw std::invalid_argument(k + " advice \"" + o.advice + "\" not understood: " + t.refusal);
  if (t.grounded_text != o.advice) std::printf("grounded as \"%s\"\n", t.grounded_text.c_str());
  const std::string& note = t.grounded->reason();
  if (!corrective) {
    std::printf("%s: P(point inside the advised region) = %.4f%s%s\n", k.c_str(), t.grounded->InsideProbability({p})[0],
                note.empty() ? "" : "; ", note.c_str());
  } else {
    const Eigen::Vector3d c = t.grounded->Corrected({p})[0];
    std::printf("%s: corrected point = %.4f,%.4f,%.4f%s%s\n", k.c_str(), c.x(), c.y(), c.z(), note.empty() ? "" : "; ", note.c_str());
  }
}

struct EvalGroundingOpts {
  std::string models;
  int points = 100000;
  uint64_t seed = 7;
};

}  // namespace

// Points (|x|, |z| about 1 m) enter the network times the scale, in float; 1e4 keeps them and the
// first layer's sums far from overflow (1e308 made them infinite, then NaN), and is 50 times the
// recipes' 200.
constexpr double kMaxCoordinateScale = 1e4;

void RegisterAdvice(CLI::App* app) {
  CLI::App* train = app->get_subcommand("train");
  auto* tg = train->add_subcommand("grounding", "Pre-train an advice grounding model");
  auto o = std::make_shared<TrainGroundingOpts>();
  tg->add_option("--kind", o->kind, "restrictive or corrective")->check(CLI::IsMember({"restrictive", "corrective"}));
  tg->add_option("--out", o->out, "Output directory (writes KIND.blkm)")->required();
  tg->add_option("--steps", o->config.steps, "Optimisation steps")->check(PositiveNumber());
  tg->add_option("--seed", o->config.seed, "Random seed");
  tg->add_option("--coordinate-scale", o->config.coordinate_scale, "Input coordinate scale (1/m)")
      ->check(FiniteRange(0.0, kMaxCoordinateScale, true));
  tg->add_option("--final-lr", o->config.final_lr_fraction, "Final learning rate as a fraction of the first (linear decay)")
      ->check(FiniteRange(0.0, 1.0));
  tg->add_option("--eval-points", o->eval_points, "Points for the final accuracy")->check(PositiveNumber());
  tg->add_option("--sentences-per-batch", o->config.sentences_per_batch, "Sentences per step (their LSTMs run as one batch)")
      ->check(CLI::Range(1, 4096));
  tg->add_option("--lr", o->config.learning_rate, "Adam learning rate (the first; see --final-lr)")->check(FiniteRange(0.0, 1.0, true));
  tg->add_option("--points-per-sentence", o->config.points_per_sentence, "Points per sentence in a step")->check(CLI::Range(2, 1024));
  tg->add_option("--embed", o->config.embed, "Word embedding width")->check(CLI::Range(1, learn::kMaxModelWidth));
  tg->add_option("--hidden", o->config.hidden, "LSTM width")->check(CLI::Range(1, learn::kMaxModelWidth));
  tg->add_option("--fc", o->config.fc, "Width of the layer that joins the sentence and the point")->check(CLI::Range(1, learn::kMaxModelWidth));
  tg->add_flag("--centred-squares", o->config.centred_squares,
               "Restrictive: the language also names input-specific squares by their centre (M9)");
  tg->add_option("--square-step", o->config.square_step_cm, "With --centred-squares: the centres' grid (cm, a divisor of 40)")
      ->check(CLI::IsMember({1, 2, 4, 5, 8, 10, 20, 40}));
  tg->add_flag("--number-values", o->config.number_values,
               "With --centred-squares: number words also enter as their value (one learned direction for all numbers)");
  tg->add_option("--square-sampling", o->config.square_sampling,
                 "With --centred-squares: how the squares' examples are drawn (balanced, or symmetric about their borders)")
      ->transform(CLI::CheckedTransformer(std::map<std::string, learn::SquareSampling>{
          {"balanced", learn::SquareSampling::kBalanced}, {"symmetric", learn::SquareSampling::kSymmetric}}));
  tg->add_option("--square-word-dropout", o->config.square_word_dropout,
                 "With --square-sampling symmetric: a square sentence's filler words become <unk> with this probability")
      ->check(FiniteRange(0.0, 0.99));
  auto* recipe = tg->add_option("--recipe", o->recipe,
                                 "The registry's recipe: quadrants (M5's model), squares (M9's) or corrective (M6's), at "
                                 "--scale; only --out, --steps and --eval-points go with it")
                     ->check(CLI::IsMember({"quadrants", "squares", "corrective"}));
  tg->add_option("--scale", o->scale, "With --recipe: paper (the table's), quick (the demo's) or smoke (the tests')")
      ->check(CLI::IsMember({"paper", "quick", "smoke"}))
      ->needs(recipe);
  for (CLI::Option* opt : tg->get_options()) {
    const std::string name = opt->get_name();
    if (name != "--recipe" && name != "--scale" && name != "--out" && name != "--steps" && name != "--eval-points" &&
        name != "--help")
      recipe->excludes(opt);
  }
  tg->callback([o, tg] {
    if (!o->recipe.empty()) {
      const GroundingFamily family = *ParseGroundingFamily(o->recipe);
      o->config = GroundingRecipe(family, *ParseScale(o->scale), tg->count("--steps") > 0 ? o->config.steps : 0);
      o->kind = learn::GroundingKindName(GroundingKindOf(family));
    }
    RunTrainGrounding(*o);
  });

  auto* g = app->add_subcommand("ground", "Ground one advice sentence at one point");
  auto go = std::make_shared<GroundOpts>();
  g->add_option("--models", go->models, "Directory with restrictive.blkm and/or corrective.blkm")->required();
  g->add_option("--advice", go->advice, "Advice text")->required();
  g->add_option("--point", go->point, "x,y,z in metres")->required();
  g->add_option("--kind", go->kind, "Only this kind")->check(CLI::IsMember({"restrictive", "corrective"}));
  g->callback([go] { RunGround(*go); });

  auto* eg = app->add_subcommand("eval-grounding", "Grounding accuracy on held-out paraphrases and fresh random points");
  auto eo = std::make_shared<EvalGroundingOpts>();
  eg->add_option("--models", eo->models, "Directory with restrictive.blkm and/or corrective.blkm")->required();
  eg->add_option("--points", eo->points, "Points per sentence set")->check(PositiveNumber());
  eg->add_option("--seed", eo->seed, "Random seed of the evaluation points");
  eg->callback([eo] {
    bool any = false;
    for (const char* k : {"restrictive", "corrective"}) {
      const fs::path p = learn::ModelDir(eo->models).Grounding(KindOf(k));
      if (!fs::exists(p)) continue;
      any = true;
      PrintEval(learn::LoadGroundingModel(p), eo->points, eo->seed);
    }
    if (!any) throw std::runtime_error(eo->models + ": no grounding model files");
  });
}

}  // namespace blocks::tools
