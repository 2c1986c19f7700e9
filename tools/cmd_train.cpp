// `blocks train baseline`: trains the source and target models with dev-set epoch selection.
#include <cstdio>

#include "blocks/agent/evaluate.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/train.h"
#include "cli_util.h"
#include "commands.h"

namespace blocks::tools {

namespace {

struct TrainOptions {
  std::string out;
  std::string data;
  learn::TrainConfig config;
  std::string protocol;   // advice models: M4 or M5
  std::string grounding;  // M5: restrictive grounding model file
};

void RunTrainBaseline(const TrainOptions& o) {
  const auto dir = ResolveData(o.data);
  const learn::Split train = learn::LoadSplit(dir, "train");
  const learn::Split dev = learn::LoadSplit(dir, "dev");
  learn::TrainConfig config = o.config;
  std::unique_ptr<learn::GroundingModel> grounding;
  std::unique_ptr<learn::AdviceSetup> advice;
  if (!o.protocol.empty()) {
    std::filesystem::create_directories(o.out);
    if (o.protocol == "M5") {
      if (o.grounding.empty()) throw std::invalid_argument("M5 needs --grounding FILE (a restrictive grounding model)");
      grounding = std::make_unique<learn::GroundingModel>(learn::LoadGroundingModel(o.grounding));
      // The frozen grounding model travels with the end-to-end model.
      learn::SaveGroundingModel(learn::ModelDir(o.out).Grounding(learn::GroundingKind::kRestrictive), *grounding);
    }
    advice = std::make_unique<learn::AdviceSetup>(learn::ParseAdviceProtocol(o.protocol), grounding.get());
    config.advice = advice.get();
    // The epoch is chosen by the test-time protocol: a person advising where the prediction is wrong.
    config.dev_error = agent::DevSelection(*advice, config.seed, config.select_with_follow, config.follow_margin);
  }
  std::printf("training %s (source and target models): %zu train / %zu dev instructions, %d epochs, seed %llu, "
              "%d thread(s) -> %s\n",
              config.name.c_str(), train.examples.size(), dev.examples.size(), config.epochs,
              static_cast<unsigned long long>(config.seed), config.threads, o.out.c_str());
  std::fflush(stdout);
  const auto result = learn::TrainBaseline(config, train, dev, o.out, [](const learn::ProgressEvent& ev) {
    std::printf("[%s] epoch %3d/%d  loss %.5f  dev mean %.3f median %.3f%s  %.1fs/epoch  ETA %s\n",
                learn::QuantityName(ev.predicts), ev.record.epoch, ev.epochs, ev.record.train_loss, ev.record.dev_mean,
                ev.record.dev_median, ev.improved ? " *" : "  ", ev.record.seconds, FormatDuration(ev.eta_seconds).c_str());
    std::fflush(stdout);
  });
  auto best = [](const std::vector<learn::EpochRecord>& h, int epoch) {
    for (const auto& r : h)
      if (r.epoch == epoch) return r;
    return learn::EpochRecord{};
  };
  const auto s = best(result.source_history, result.source_best_epoch);
  const auto t = best(result.target_history, result.target_best_epoch);
  std::printf("selected on dev: source epoch %d (dev mean %.3f), target epoch %d (dev mean %.3f)\n",
              result.source_best_epoch, s.dev_mean, result.target_best_epoch, t.dev_mean);
  std::printf("wrote %s/source.blkm, %s/target.blkm, %s/train_log.json\n", o.out.c_str(), o.out.c_str(), o.out.c_str());
}

void AddCommonOptions(CLI::App* base, TrainOptions* o) {
  base->add_option("--out", o->out, "Output directory (resumes from its checkpoints)")->required();
  base->add_option("--data", o->data, "Data directory");
  base->add_option("--epochs", o->config.epochs, "Epochs")->check(CLI::PositiveNumber);
  base->add_option("--seed", o->config.seed, "Random seed");
  base->add_option("--threads", o->config.threads, "Threads (2: source and target models train concurrently)")
      ->check(CLI::Range(1, 64));
  base->add_option("--name", o->config.name, "Row label of the model in evaluation tables");
  base->add_option("--min-count", o->config.min_word_count, "Train words seen fewer times map to <unk>")
      ->check(CLI::PositiveNumber);
  base->add_option("--board-features", o->config.model.board_features,
                   "0: the faithful Bisk model; P > 0: the board-aware variant (block logits from a "
                   "P-dimensional embedding of each block's board features)")
      ->check(CLI::NonNegativeNumber);
  base->add_flag("--shuffle", o->config.shuffle, "Shuffle the move order every epoch");
  base->add_option("--lr", o->config.adam.learning_rate, "Adam learning rate")->check(CLI::PositiveNumber);
}

}  // namespace

void RegisterTrain(CLI::App* app) {
  auto* train = app->add_subcommand("train", "Train models");
  train->require_subcommand(1);
  auto* base = train->add_subcommand("baseline", "The Bisk et al. (2016) end-to-end model (paper row M2)");
  auto o = std::make_shared<TrainOptions>();
  AddCommonOptions(base, o.get());
  base->callback([o] { RunTrainBaseline(*o); });

  auto* adv = train->add_subcommand("advice", "End-to-end restrictive-advice models (paper rows M4, M5)");
  auto a = std::make_shared<TrainOptions>();
  AddCommonOptions(adv, a.get());
  adv->add_option("--protocol", a->protocol, "M4 (advice tokens, no pre-training) or M5 (pre-trained grounding)")
      ->required()
      ->check(CLI::IsMember({"M4", "M5"}));
  adv->add_option("--grounding", a->grounding, "M5: restrictive grounding model file (blocks train grounding)");
  adv->add_option("--advice-fraction", a->config.advice_fraction, "Fraction of training examples advised per epoch")
      ->check(CLI::Range(0.0, 1.0));
  adv->add_flag("--select-with-follow", a->config.select_with_follow,
                "M5: choose the epoch on dev with the advised predictions following their advice");
  adv->add_option("--follow-margin", a->config.follow_margin,
                  "With --select-with-follow: how far inside the advised region (m) a followed prediction must lie")
      ->check(CLI::Range(0.0, learn::kBoardHalf));
  adv->callback([a] {
    if (a->config.select_with_follow && a->protocol != "M5")
      throw std::invalid_argument("--select-with-follow needs --protocol M5 (following uses its grounding model)");
    if (a->config.name == "M2") a->config.name = a->protocol + (a->config.model.board_features > 0 ? "-board" : "");
    RunTrainBaseline(*a);
  });
}

}  // namespace blocks::tools
