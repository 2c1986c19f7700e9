// `blocks episode`: one instruction predicted, executed in physics and rendered.
#include <cstdio>

#include "commands.h"
#include "episode.h"
#include "scene_file.h"

namespace blocks::tools {

namespace fs = std::filesystem;

namespace {

struct EpisodeOpts {
  std::string models, scene, instruction, data, split = "test", advice, out, view = "top";
  int index = -1;
  int size = 512;
  bool no_follow = false;
};

void RunEpisodeCommand(const EpisodeOpts& o) {
  const ModelPair models = LoadModelPair(o.models);
  const AdviceContext advice = LoadAdvice(models);
  EpisodeInput in;
  if (!o.scene.empty()) {
    if (o.index >= 0) throw std::invalid_argument("give either --scene or --split/--index, not both");
    const SceneFile sf = LoadSceneFile(o.scene);
    in.world = WorldFromScene(sf);
    in.name = sf.name;
    if (!o.instruction.empty()) {
      in.instruction = o.instruction;
    } else if (!sf.instructions.empty()) {
      in.instruction = sf.instructions[0].text;
      if (sf.instructions[0].source) in.gold_source = Eigen::Vector3d(sf.instructions[0].source->data());
      if (sf.instructions[0].target) in.gold_target = Eigen::Vector3d(sf.instructions[0].target->data());
    } else {
      throw std::invalid_argument(o.scene + ": no instructions; pass --instruction TEXT");
    }
  } else {
    if (o.index < 0) throw std::invalid_argument("give --scene FILE [--instruction TEXT] or --split S --index N");
    const learn::Split split = learn::LoadSplit(ResolveData(o.data), o.split);
    if (o.index >= static_cast<int>(split.examples.size()))
      throw std::invalid_argument("--index " + std::to_string(o.index) + " outside the " + o.split + " split");
    const auto& ex = split.examples[static_cast<size_t>(o.index)];
    in.world = ex.world;
    in.instruction = o.instruction.empty() ? ex.instruction : o.instruction;
    in.gold_source = ex.source;
    in.gold_target = ex.target;
    in.name = o.split + " " + std::to_string(o.index);
  }
  in.advice = o.advice;
  in.follow = !o.no_follow;
  fs::create_directories(o.out);
  if (!fs::is_directory(o.out)) throw std::runtime_error(o.out + ": cannot create output directory");
  render::Renderer renderer;
  render::RenderOptions ro;
  ro.width = ro.height = o.size;
  ro.view = o.view == "top" ? render::View::kTop : render::View::kPerspective;
  const auto r = RunEpisode(models, advice, in, &renderer, ro, o.out);
  std::printf("%s\n", r.record.dump(2).c_str());
}

}  // namespace

void RegisterEpisode(CLI::App* app) {
  auto* cmd = app->add_subcommand("episode", "Predict, execute in physics and render one instruction");
  auto o = std::make_shared<EpisodeOpts>();
  cmd->add_option("--models", o->models, "Model directory (source.blkm, target.blkm[, restrictive.blkm])")->required();
  cmd->add_option("--scene", o->scene, "Scene file");
  cmd->add_option("--instruction", o->instruction, "Instruction text (default: the scene's or the data's)");
  cmd->add_option("--data", o->data, "Data directory");
  cmd->add_option("--split", o->split, "train, dev or test")->check(CLI::IsMember({"train", "dev", "test"}));
  cmd->add_option("--index", o->index, "Instruction index in the split")->check(CLI::NonNegativeNumber);
  cmd->add_option("--advice", o->advice, "Advice text (advice models only)");
  cmd->add_flag("--no-follow", o->no_follow, "Use the network's advised prediction as it is (no FollowRestrictiveAdvice)");
  cmd->add_option("--view", o->view, "top or perspective")->check(CLI::IsMember({"top", "perspective"}));
  cmd->add_option("--size", o->size, "Image side in px")->check(CLI::Range(16, 4096));
  cmd->add_option("--out", o->out, "Output directory")->required();
  cmd->callback([o] { RunEpisodeCommand(*o); });
}

}  // namespace blocks::tools
