// `blocks train baseline`: trains the source and target models with dev-set epoch selection.
#include <cstdio>
#include <string>
#include <vector>

#include "blocks/agent/evaluate.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/region_classifier.h"
#include "blocks/learn/train.h"
#include "common/util.h"
#include "cli/commands.h"
#include "experiments/recipes.h"

namespace blocks::tools {

namespace {

struct TrainOptions {
  std::string out;
  std::string data;
  learn::TrainConfig config;
  std::string protocol;   // advice models: M4, M5 or M6
  std::string grounding;  // M5: restrictive grounding model file; M6: corrective
  std::string init;       // M6: the trained M2 directory to continue from
  std::string absent_slots = "auto";  // baseline: auto = Bisk's padding for the faithful model, masked for board-aware
  double loss_scale = 0;              // baseline: 0 = auto (1/2 faithful, 1 board-aware)
  std::string features = "relational";  // auto: the block features
  std::string source_readout = "mode", target_readout = "mode";  // auto
};

void RunTrainBaseline(const TrainOptions& o) {
  const auto dir = ResolveData(o.data);
  const Splits data{learn::LoadSplit(dir, "train"), learn::LoadSplit(dir, "dev")};
  learn::CheckSplitsShareNoTask({&data.train, &data.dev});
  PairRecipe recipe;
  recipe.config = o.config;
  if (o.config.auto_model) {
    // MakeAuto sets each head's objective (TrainConfig::auto_model); only the feature set is chosen here.
    recipe.config.auto_features = learn::ParseBlockFeatureSet(o.features);
    recipe.config.source_readout = learn::ParseMixtureReadout(o.source_readout);
    recipe.config.target_readout = learn::ParseMixtureReadout(o.target_readout);
  } else if (o.protocol.empty()) {
    // The faithful model defaults to Bisk's recipe; the board-aware one keeps the masked defaults.
    learn::BaselineConfig& m = recipe.config.model;
    if (m.board_features == 0) learn::MakeBiskFaithful(&m);
    if (o.absent_slots != "auto") m.absent_slots = learn::ParseAbsentSlots(o.absent_slots);
    if (o.loss_scale > 0) m.loss_scale = o.loss_scale;
  }
  recipe.protocol = o.protocol.empty() ? learn::AdviceProtocol::kNone : learn::ParseAdviceProtocol(o.protocol);
  recipe.grounding = o.grounding;
  recipe.init_dir = o.init;
  const auto result = TrainPair(recipe, data, o.out);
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
  base->add_option("--epochs", o->config.epochs, "Epochs")->check(PositiveNumber());
  base->add_option("--seed", o->config.seed, "Random seed");
  base->add_option("--threads", o->config.threads, "Threads (2: source and target models train concurrently)")
      ->check(CLI::Range(1, 64));
  base->add_option("--name", o->config.name, "Row label of the model in evaluation tables");
  base->add_option("--min-count", o->config.min_word_count, "Train words seen fewer times map to <unk>")
      ->check(PositiveNumber());
  base->add_option("--board-features", o->config.model.board_features,
                   "0: the faithful Bisk model; P > 0: the board-aware variant (block logits from a "
                   "P-dimensional embedding of each block's board features)")
      ->check(NonNegativeNumber());
  base->add_flag("--shuffle", o->config.shuffle, "Shuffle the move order every epoch");
  base->add_option("--lr", o->config.adam.learning_rate, "Adam learning rate")->check(FiniteRange(0.0, 1.0, true));
  base->add_option("--weight-average", o->config.weight_average,
                   "Decay of a moving average of the parameters, which dev evaluates and the model files hold (0: off)")
      ->check(FiniteRange(0.0, 0.99999));
}

struct RecipeOptions {
  std::string family, scale = "paper", out, data, grounding, init;
  RecipeInputs inputs;
};

// `train recipe`: a family's pair exactly as `table` (paper), `demo` (quick) or the tests (smoke) train it.
void RunTrainRecipe(const RecipeOptions& o) {
  const auto dir = ResolveData(o.data);
  const Splits data{learn::LoadSplit(dir, "train"), learn::LoadSplit(dir, "dev")};
  learn::CheckSplitsShareNoTask({&data.train, &data.dev});
  RecipeInputs in = o.inputs;
  in.grounding = o.grounding;
  in.init_dir = o.init;
  const PairRecipe recipe = Recipe(*ParseFamily(o.family), *ParseScale(o.scale), in);
  if (recipe.grounding.empty() && !o.grounding.empty())
    throw std::invalid_argument("--grounding: family " + o.family + " reads no grounding model");
  if (recipe.init_dir.empty() && !o.init.empty())
    throw std::invalid_argument("--init: family " + o.family + " continues no trained pair (only m6 does)");
  const auto result = TrainPair(recipe, data, o.out);
  std::printf("selected on dev: source epoch %d, target epoch %d; wrote %s/source.blkm, %s/target.blkm, %s/train_log.json\n",
              result.source_best_epoch, result.target_best_epoch, o.out.c_str(), o.out.c_str(), o.out.c_str());
}

struct RegionOptions {
  std::string out, data;
  learn::RegionTrainConfig config;
};

void RunTrainRegions(const RegionOptions& o) {
  const auto dir = ResolveData(o.data);
  const Splits data{learn::LoadSplit(dir, "train"), learn::LoadSplit(dir, "dev")};
  learn::CheckSplitsShareNoTask({&data.train, &data.dev});
  std::printf("training the region classifiers (source and target): %zu train / %zu dev instructions, %d epochs, "
              "lr %g, seed %llu -> %s\n",
              data.train.examples.size(), data.dev.examples.size(), o.config.epochs, o.config.adam.learning_rate,
              static_cast<unsigned long long>(o.config.seed), o.out.c_str());
  std::fflush(stdout);
  const auto r = TrainRegions(o.config, data, o.out);
  const learn::ModelDir layout(o.out);
  std::printf("selected on dev: source epoch %d, target epoch %d; wrote %s, %s, %s\n", r.best_epoch[0], r.best_epoch[1],
              layout.RegionClassifier(learn::Quantity::kSource).c_str(), layout.RegionClassifier(learn::Quantity::kTarget).c_str(),
              layout.RegionLog().c_str());
}

}  // namespace

void RegisterTrain(CLI::App* app) {
  auto* train = app->add_subcommand("train", "Train models");
  train->require_subcommand(1);
  auto* base = train->add_subcommand("baseline", "The Bisk et al. (2016) end-to-end model (paper row M2)");
  auto o = std::make_shared<TrainOptions>();
  AddCommonOptions(base, o.get());
  base->add_option("--absent-slots", o->absent_slots,
                   "auto (bisk_padding for the faithful model, masked for board-aware), masked (no weight on slots without a "
                   "block) or bisk_padding (as Bisk's code: (-1,-1,-1) in an unmasked softmax)")
      ->check(CLI::IsMember({"auto", "masked", "bisk_padding"}));
  base->add_option("--loss-scale", o->loss_scale, "Loss = scale x squared error (default: 1/2, Bisk's quadloss, for the "
                   "faithful model; 1 for board-aware)")
      ->check(FiniteRange(0.01, 100.0));
  base->callback([o] { RunTrainBaseline(*o); });

  auto* aut = train->add_subcommand("auto", "The no-person model 'auto': block choice for the source, a reference "
                                             "mixture with per-block offsets for the target, relational block features");
  auto m = std::make_shared<TrainOptions>();
  ApplyAutoRecipe(&m->config);
  m->features = learn::BlockFeatureSetName(m->config.auto_features);
  m->source_readout = learn::MixtureReadoutName(m->config.source_readout);
  m->target_readout = learn::MixtureReadoutName(m->config.target_readout);
  AddCommonOptions(aut, m.get());
  aut->add_option("--source-sigma", m->config.source_sigma, "Mixture standard deviation of the source head (block lengths)")
      ->check(FiniteRange(0.01, 100.0));
  aut->add_option("--target-sigma", m->config.target_sigma, "Mixture standard deviation of the target head (block lengths)")
      ->check(FiniteRange(0.01, 100.0));
  aut->add_option("--source-readout-loss", m->config.source_readout_loss,
                  "Weight of the source readout's distance to gold (block lengths) added to the mixture's loss")
      ->check(FiniteRange(0.0, 100.0));
  aut->add_option("--target-readout-loss", m->config.target_readout_loss,
                  "Weight of the target readout's distance to gold (block lengths) added to the mixture's loss")
      ->check(FiniteRange(0.0, 100.0));
  aut->add_option("--source-readout", m->source_readout, "mode (the likeliest block) or mean (the mixture's mean)")
      ->check(CLI::IsMember({"mode", "mean"}));
  aut->add_option("--target-readout", m->target_readout, "mode (the likeliest reference's proposal) or mean")
      ->check(CLI::IsMember({"mode", "mean"}));
  AddTrueOrFalse(aut, "--mirror", &m->config.mirror,
                 "Also train on every move mirrored left to right (left/right words swapped)");
  AddTrueOrFalse(aut, "--flip", &m->config.flip,
                 "Also train on the top-to-bottom flips of those moves (vertical words swapped; instructions "
                 "whose words could mean height are left out)");
  AddTrueOrFalse(aut, "--source-mirror-average", &m->config.source_mirror_average,
                 "The source readout averages the prediction with its mirror image's");
  AddTrueOrFalse(aut, "--target-mirror-average", &m->config.target_mirror_average,
                 "The target readout averages the prediction with its mirror image's");
  AddTrueOrFalse(aut, "--target-source-feature", &m->config.target_source_feature,
                 "The target model reads which block is moved (the source model's likeliest block)");
  aut->add_option("--target-source-aux", m->config.target_source_aux,
                  "Weight of an auxiliary loss that trains the target model to choose the moved block too")
      ->check(FiniteRange(0.0, 100.0));
  aut->add_option("--source-relation", m->config.source_relation,
                  "Relation units of a second hop over the blocks for the source model (0: none): the instruction "
                  "also chooses an anchor block and scores each block by where it lies from it")
      ->check(CLI::Range(0, 256));
  aut->add_option("--target-relation", m->config.target_relation, "The same for the target model")
      ->check(CLI::Range(0, 256));
  AddTrueOrFalse(aut, "--target-landmarks", &m->config.target_landmarks,
                 "The target's references include 9 board points (centre, edges, corners)");
  AddTrueOrFalse(aut, "--attention", &m->config.model.attention, "Add an attention-weighted sum of the words' hidden states");
  AddTrueOrFalse(aut, "--direction-attention", &m->config.model.direction_attention,
                 "The target's direction head reads its own attention over the words");
  aut->add_option("--word-dropout", m->config.word_dropout, "Probability that a training word becomes <unk>")
      ->check(FiniteRange(0.0, 0.9));
  aut->add_option("--features", m->features, "Block features: basic (M2-board's 10) or relational (36)")
      ->check(CLI::IsMember({"basic", "relational"}));
  aut->add_option("--embed", m->config.model.embed, "Word embedding size")->check(CLI::Range(8, 1024));
  aut->add_option("--hidden", m->config.model.hidden, "LSTM size")->check(CLI::Range(8, 1024));
  aut->add_option("--target-hidden", m->config.target_hidden, "LSTM size of the target model (0: --hidden)")->check(CLI::Range(0, 1024));
  aut->add_option("--directions", m->config.model.directions, "Learned offset directions of the target head")->check(CLI::Range(1, 64));
  aut->add_option("--dropout", m->config.model.dropout, "Dropout on the LSTM's last hidden state")->check(FiniteRange(0.0, 0.9));
  aut->callback([m] {
    if (m->config.model.board_features < 1) throw std::invalid_argument("train auto needs --board-features >= 1 (it chooses blocks by their features)");
    RunTrainBaseline(*m);
  });

  auto* adv = train->add_subcommand("advice", "End-to-end restrictive-advice models (paper rows M4, M5)");
  auto a = std::make_shared<TrainOptions>();
  AddCommonOptions(adv, a.get());
  adv->add_option("--protocol", a->protocol,
                  "M4 (advice tokens, no pre-training), M5 (restrictive advice through pre-trained grounding) or M6 "
                  "(corrective advice through pre-trained grounding, continuing a trained M2 pair)")
      ->required()
      ->check(CLI::IsMember({"M4", "M5", "M6"}));
  adv->add_option("--grounding", a->grounding,
                  "M5: restrictive, M6: corrective grounding model file (blocks train grounding)");
  adv->add_option("--init", a->init, "M6: the trained M2 directory whose models the second iteration continues");
  adv->add_flag("--centred-squares", a->config.centred_squares,
                "M5 (the paper's M9): train with input-specific squares around the gold coordinate; the epoch is "
                "chosen with squares around the network's own prediction");
  adv->add_option("--square-jitter", a->config.square_jitter,
                  "With --centred-squares: shift each training square by up to this much (m) in x and z")
      ->check(FiniteRange(0.0, 0.4));
  adv->add_flag("--advise-when-wrong", a->config.advise_when_wrong,
                "M6: advise the examples whose current prediction is in the wrong quadrant (not a random fraction)");
  adv->add_option("--advice-fraction", a->config.advice_fraction, "Fraction of training examples advised per epoch")
      ->check(FiniteRange(0.0, 1.0));
  adv->add_flag("--select-with-follow", a->config.select_with_follow,
                "M5: choose the epoch on dev with the advised predictions following their advice");
  adv->add_option("--follow-margin", a->config.follow_margin,
                  "With --select-with-follow: how far inside the advised region (m) a followed prediction must lie")
      ->check(FiniteRange(0.0, learn::kBoardHalf));
  auto* rec = train->add_subcommand("recipe", "A model pair of the recipe registry, as table (paper), demo (quick) or the "
                                               "tests (smoke) train it");
  auto ro = std::make_shared<RecipeOptions>();
  std::vector<std::string> families;
  for (const Family f : kFamilies) families.push_back(FamilyPrefix(f));
  rec->add_option("--family", ro->family, "The family, by the table's folder prefix")->required()->check(CLI::IsMember(families));
  rec->add_option("--scale", ro->scale, "paper, quick or smoke")->check(CLI::IsMember({"paper", "quick", "smoke"}));
  rec->add_option("--out", ro->out, "Output directory (resumes from its checkpoints)")->required();
  rec->add_option("--data", ro->data, "Data directory");
  rec->add_option("--seed", ro->inputs.seed, "Random seed")->check(CLI::Range(1, 1000000));
  rec->add_option("--threads", ro->inputs.threads, "Threads (2: source and target models train concurrently)")->check(CLI::Range(1, 64));
  rec->add_option("--epochs", ro->inputs.epochs, "Epochs instead of the recipe's")->check(PositiveNumber());
  rec->add_option("--grounding", ro->grounding,
                  "m5, m5board, m9, m9board: the restrictive grounding model (train grounding --recipe quadrants, or squares "
                  "for m9); m6: the corrective one");
  rec->add_option("--init", ro->init, "m6: the trained M2 pair it continues");
  rec->callback([ro] { RunTrainRecipe(*ro); });

  auto* reg = train->add_subcommand("regions", "The region classifiers that self-generate advice (paper's A1-A3, M7-M8)");
  auto r = std::make_shared<RegionOptions>();
  reg->add_option("--out", r->out, "Output directory (resumes from its checkpoints)")->required();
  reg->add_option("--data", r->data, "Data directory");
  reg->add_option("--epochs", r->config.epochs, "Epochs")->check(PositiveNumber());
  reg->add_option("--seed", r->config.seed, "Random seed");
  reg->add_option("--threads", r->config.threads, "Threads (2: source and target classifiers train concurrently)")
      ->check(CLI::Range(1, 64));
  reg->add_option("--lr", r->config.adam.learning_rate, "Adam learning rate (the paper: 1e-4)")->check(FiniteRange(0.0, 1.0, true));
  reg->add_option("--dropout", r->config.model.dropout, "Dropout on the LSTM's last hidden state")->check(FiniteRange(0.0, 0.9));
  reg->add_option("--min-count", r->config.min_word_count, "Train words seen fewer times map to <unk>")->check(PositiveNumber());
  reg->callback([r] { RunTrainRegions(*r); });

  adv->callback([a] {
    if (a->config.select_with_follow && a->protocol != "M5")
      throw std::invalid_argument("--select-with-follow needs --protocol M5 (following uses its grounding model)");
    if (a->config.name == "M2") a->config.name = a->protocol + (a->config.model.board_features > 0 ? "-board" : "");
    RunTrainBaseline(*a);
  });
}

}  // namespace blocks::tools
