// A tiny M5 model directory for tests (the agent layer's, the server's): built in memory in a few
// seconds, written as `blocks train advice --protocol M5` writes it.
#pragma once

#include <filesystem>
#include <functional>

#include "data_dir.h"
#include "blocks/learn/advice_model.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/train.h"

namespace blocks::testing {

// A model directory as `blocks train advice --protocol M5` writes it, from tiny in-memory runs:
// a restrictive grounding model (3,000 steps: its boundaries are good enough to follow), a
// corrective one, and a one-epoch M5 pair on a few training moves (built once per test binary).
// `edit` changes the restrictive grounding model before the pair is trained on it.
inline void BuildTinyM5With(const std::filesystem::path& d, const std::function<void(learn::GroundingModel*)>& edit) {
    std::filesystem::create_directories(d);
    const learn::ModelDir layout(d);
    learn::GroundingTrainConfig gc;
    gc.steps = 3000;
    gc.coordinate_scale = 200;
    gc.final_lr_fraction = 0.01;
    learn::GroundingModel g = learn::TrainGrounding(learn::GroundingKind::kRestrictive, gc, nullptr);
    if (edit) edit(&g);
    learn::SaveGroundingModel(layout.Grounding(learn::GroundingKind::kRestrictive), g);
    learn::GroundingTrainConfig cc;
    cc.steps = 300;
    learn::SaveGroundingModel(layout.Grounding(learn::GroundingKind::kCorrective),
                              learn::TrainGrounding(learn::GroundingKind::kCorrective, cc, nullptr));
    const learn::AdviceSetup setup(learn::AdviceProtocol::kM5, &g);
    const learn::Split train = learn::LoadSplit(DataDir(), "train");
    learn::TrainConfig c;
    c.name = "M5";
    c.epochs = 1;
    c.model.embed = 16;
    c.model.hidden = 16;
    c.max_train_moves = 20;
    c.advice = &setup;
    for (const auto q : learn::kQuantities) {
      learn::BaselineModel m;
      learn::TrainBaselineInMemory(c, q, train, &m);
      learn::SaveBaselineModel(layout.Model(q), m);
    }
}

inline void BuildTinyM5(const std::filesystem::path& d) { BuildTinyM5With(d, nullptr); }

}  // namespace blocks::testing
