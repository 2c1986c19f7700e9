// The demo's models: a quick baseline (M2), advice model (M5, with its grounding model) and
// no-person model (auto), each the registry's quick recipe (recipes.h), trained into a cache
// unless a finished run of that recipe is there, on one progress line with one ETA.
#pragma once

#include <filesystem>

#include "experiments/recipes.h"

namespace blocks::tools {

struct QuickModelOptions {
  std::filesystem::path cache = "out/models";
  // > 0: instead of the quick recipes' own
  int baseline_epochs = 0, advice_epochs = 0, auto_epochs = 0, grounding_steps = 0;
  int threads = 2;
};

struct QuickModels {
  std::filesystem::path baseline, m5, no_person;  // CACHE/demo-baseline, demo-m5, demo-auto
};

// Trains what the cache lacks (each resumes from its checkpoints). A folder holding models of
// another recipe (an earlier version's) is refused, naming it, rather than evaluated as the demo's.
QuickModels TrainQuickModels(const QuickModelOptions& options, const Splits& data);

}  // namespace blocks::tools
