#include "experiments/quick_models.h"

#include <stdexcept>
#include <string>

#include "blocks/learn/model_dir.h"
#include "blocks/learn/train.h"
#include "experiments/training_progress.h"

namespace blocks::tools {

namespace fs = std::filesystem;

QuickModels TrainQuickModels(const QuickModelOptions& o, const Splits& data) {
  QuickModels m{o.cache / "demo-baseline", o.cache / "demo-m5", o.cache / "demo-auto"};
  const PairRecipe base = Recipe(Family::kM2, Scale::kQuick, {1, o.threads, o.baseline_epochs, {}, {}});
  const PairRecipe no_person = Recipe(Family::kAuto, Scale::kQuick, {1, o.threads, o.auto_epochs, {}, {}});
  const fs::path grounding = learn::ModelDir(m.m5).Grounding(learn::GroundingKind::kRestrictive);
  const PairRecipe m5 = Recipe(Family::kM5, Scale::kQuick, {1, o.threads, o.advice_epochs, grounding, {}});
  const learn::GroundingTrainConfig gc = GroundingRecipe(GroundingFamily::kQuadrants, Scale::kQuick, o.grounding_steps);
  // A cached model is reused only when its checkpoints are of this recipe (an older version's are
  // refused, naming the folder, rather than silently evaluated); unfinished runs resume.
  const auto finished = [&](const PairRecipe& r, const fs::path& dir) {
    try {
      return learn::FinishedRun(PreparePair(r)->config, data.train, dir);
    } catch (const std::runtime_error& e) {
      throw std::runtime_error(dir.string() + " holds models of another recipe (an earlier version's?); delete it or pass "
                               "another --cache to train them afresh. " + e.what());
    }
  };
  const bool grounding_cached = fs::exists(grounding);
  // The whole demo's training on one progress line, with one ETA for all of it.
  TrainingProgress progress(stdout);
  const bool base_done = finished(base, m.baseline), auto_done = finished(no_person, m.no_person);
  bool m5_done = grounding_cached && finished(m5, m.m5);
  const size_t base_step = progress.Plan("M2", base.config.epochs * PairEpochCoreSeconds("m2"), base_done);
  const size_t grounding_step = progress.Plan("grounding", gc.steps * kRestrictiveStepCoreSeconds, grounding_cached);
  const size_t m5_step = progress.Plan("M5", m5.config.epochs * PairEpochCoreSeconds("m5"), m5_done);
  const size_t auto_step = progress.Plan("auto", no_person.config.epochs * PairEpochCoreSeconds("auto"), auto_done);
  const auto train_pair = [&](const PairRecipe& r, const fs::path& dir, const std::string& what, size_t step) {
    progress.Say("training " + what + " into " + dir.string());
    TrainPair(r, data, dir, &progress, step);
    progress.Finish(step);
  };
  const std::string threads = std::to_string(o.threads);
  if (!base_done)
    train_pair(base, m.baseline, "a quick baseline (M2, " + std::to_string(base.config.epochs) + " epochs, " + threads +
                                     " threads; resumable)", base_step);
  if (!grounding_cached) {
    progress.Say("pre-training the restrictive grounding model (" + std::to_string(gc.steps) + " steps)");
    TrainGroundingFile(learn::GroundingKind::kRestrictive, gc, grounding, nullptr, &progress, grounding_step);
    progress.Finish(grounding_step);
    m5_done = finished(m5, m.m5);
    if (m5_done) progress.Finish(m5_step);
  }
  if (!m5_done)
    train_pair(m5, m.m5, "a quick advice model (M5, " + std::to_string(m5.config.epochs) + " epochs)", m5_step);
  if (!auto_done)
    train_pair(no_person, m.no_person,
               "a quick no-person model (auto, " + std::to_string(no_person.config.epochs) + " epochs; resumable)", auto_step);
  progress.End();
  return m;
}

}  // namespace blocks::tools
