// `blocks episode`: one instruction predicted, advised, executed in physics and rendered.
#include <cstdio>

#include "blocks/agent/episode.h"
#include "blocks/learn/model_io.h"
#include "common/util.h"
#include "cli/commands.h"
#include "media/episode_images.h"
#include "media/scene_file.h"

namespace blocks::tools {

namespace fs = std::filesystem;

namespace {

struct EpisodeOpts {
  std::string models, scene, instruction, data, split = "test", advice, advice_about = "auto", out, view = "top";
  int index = -1;
  int size = 512;
  bool no_follow = false;
  bool allow_unknown_words = false;
  bool animate = false;
  bool allow_unfinished = false;
};

void RunEpisodeCommand(const EpisodeOpts& o) {
  agent::LoadOptions lo;
  lo.threads = InteractiveThreads();
  lo.allow_unfinished = o.allow_unfinished;
  const agent::ModelSet models = agent::ModelSet::Load(o.models, lo);
  WarnIfUnfinished(models);
  agent::EpisodeRequest req;
  if (!o.scene.empty()) {
    if (o.index >= 0) throw std::invalid_argument("give either --scene or --split/--index, not both");
    const SceneFile sf = LoadSceneFile(o.scene);
    req.world = WorldFromScene(sf);
    req.context.name = sf.name;
    if (!o.instruction.empty()) {
      req.context.instruction = o.instruction;
    } else if (!sf.instructions.empty()) {
      const SceneInstruction& si = sf.instructions[0];
      req.context.instruction = si.text;
      if (si.source && si.target)
        req.context.gold = agent::GoldMove{Eigen::Vector3d(si.source->data()), Eigen::Vector3d(si.target->data()), -1};
    } else {
      throw std::invalid_argument(o.scene + ": no instructions; pass --instruction TEXT");
    }
  } else {
    if (o.index < 0) throw std::invalid_argument("give --scene FILE [--instruction TEXT] or --split S --index N");
    const learn::Split split = learn::LoadSplit(ResolveData(o.data), o.split);
    if (o.index >= static_cast<int>(split.examples.size()))
      throw std::invalid_argument("--index " + std::to_string(o.index) + " outside the " + o.split + " split");
    const auto& ex = split.examples[static_cast<size_t>(o.index)];
    req.world = ex.world;
    req.context = agent::ContextOf(ex, o.split, o.index);
    if (!o.instruction.empty()) req.context.instruction = o.instruction;
  }
  if (!o.advice.empty()) {
    agent::GivenAdvice g;
    g.text.text = o.advice;
    g.text.kind = agent::KindOfText(o.advice);
    if (o.advice_about != "auto") g.about = learn::ParseQuantity(o.advice_about);
    req.advice.push_back(g);
  }
  // Before any advice is read or anything written: an instruction of no known word is refused.
  const agent::InstructionWords words = agent::CheckInstructionWords(models, req.context.instruction, o.allow_unknown_words);
  agent::FollowSettings follow;
  follow.enabled = !o.no_follow;
  const agent::EpisodeResult e = agent::RunEpisode(models, req, follow, o.animate ? agent::Frames::kAnimate : agent::Frames::kNone);
  render::Renderer renderer;
  render::RenderOptions ro;
  ro.width = ro.height = o.size;
  ro.view = o.view == "top" ? render::View::kTop : render::View::kPerspective;
  const agent::MoveRecord r = WriteEpisodeFolder(renderer, e, ro, o.out);
  const nlohmann::json j = agent::ToJson(r);
  std::printf("instruction: %s\n", words.Describe().c_str());
  for (const auto q : learn::kQuantities)
    for (const auto& s : e.plan.of(q).steps) std::printf("%s\n", agent::DescribeAdviceStep(s).c_str());
  std::printf("%s\n", j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace).c_str());
}

}  // namespace

void RegisterEpisode(CLI::App* app) {
  auto* cmd = app->add_subcommand("episode", "Predict, execute in physics and render one instruction");
  auto o = std::make_shared<EpisodeOpts>();
  cmd->add_option("--models", o->models, "Model directory (source.blkm, target.blkm[, restrictive.blkm])")->required();
  cmd->add_option("--scene", o->scene, "Scene file");
  auto* instruction = cmd->add_option("--instruction", o->instruction, "Instruction text (default: the scene's or the data's)");
  cmd->add_option("--data", o->data, "Data directory");
  AddAllowUnfinished(cmd, &o->allow_unfinished);
  cmd->add_option("--split", o->split, "train, dev or test")->check(CLI::IsMember({"train", "dev", "test"}));
  cmd->add_option("--index", o->index, "Instruction index in the split")->check(NonNegativeNumber());
  cmd->add_option("--advice", o->advice, "Advice text (advice models; corrective advice needs a corrective model)");
  cmd->add_option("--advice-about", o->advice_about,
                  "What the advice is about: source, target, or auto (from its words: \"block\" or \"source\" "
                  "without \"target\" is the source, anything else the target)")
      ->check(CLI::IsMember({"auto", "source", "target"}));
  cmd->add_flag("--no-follow", o->no_follow, "Use the network's advised prediction as it is (no FollowRestrictiveAdvice)");
  cmd->add_flag("--allow-unknown-words", o->allow_unknown_words,
                "Run an instruction none of whose words the models know (refused otherwise: it gets the same guess as any such text)");
  cmd->add_option("--view", o->view, "top or perspective")->check(CLI::IsMember({"top", "perspective"}));
  cmd->add_option("--size", o->size, "Image side in px")->check(CLI::Range(16, 4096));
  cmd->add_flag("--animate", o->animate, "Also write episode.gif: the move in physics, in the perspective view");
  cmd->add_option("--out", o->out, "Output directory")->required();
  cmd->callback([o, instruction] {
    if (instruction->count() > 0 && o->instruction.find_first_not_of(" \t\r\n") == std::string::npos)
      throw std::invalid_argument("--instruction is empty");
    RunEpisodeCommand(*o);
  });
}

}  // namespace blocks::tools
