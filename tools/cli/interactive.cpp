// `blocks interactive`: a terminal session (agent::Session). Type an instruction to see the
// prediction (and a freshly rendered image); type restrictive advice ("the target is in the lower
// left", "the block you should move is in the upper right") to see the advised prediction,
// corrective advice ("move it down") to shift it, or "retry" for the next most likely quadrant;
// advice about each coordinate holds until "go" executes the move in physics and renders the
// result; "quit" ends. Reads standard input line by line, so a script can drive it.
#include <cstdio>
#include <iostream>

#include "blocks/agent/convert.h"
#include "blocks/agent/session.h"
#include "common/files.h"
#include "common/util.h"
#include "cli/commands.h"
#include "media/episode_images.h"
#include "media/scene_file.h"

namespace blocks::tools {

namespace fs = std::filesystem;

namespace {

struct InteractiveOpts {
  std::string models, scene, data, split = "test", out = "out/interactive";
  std::string corrective, advisor;
  int index = -1;
  bool no_follow = false;
  bool allow_unfinished = false;
  bool allow_unknown_words = false;
};

void PrintPoint(const char* label, const Eigen::Vector3d& p) { std::printf("%s (%.3f, %.3f, %.3f)", label, p.x(), p.y(), p.z()); }

void RunInteractive(const InteractiveOpts& o) {
  agent::LoadOptions lo;
  lo.threads = InteractiveThreads();
  lo.corrective_file = o.corrective;
  lo.advisor_dir = o.advisor;
  lo.allow_unfinished = o.allow_unfinished;
  const agent::ModelSet models = agent::ModelSet::Load(o.models, lo);
  WarnIfUnfinished(models);
  learn::World world;
  if (!o.scene.empty()) {
    world = WorldFromScene(LoadSceneFile(o.scene));
  } else {
    const learn::Split split = learn::LoadSplit(ResolveData(o.data), o.split);
    const int i = o.index < 0 ? 0 : o.index;
    if (i >= static_cast<int>(split.examples.size())) throw std::invalid_argument("--index outside the split");
    world = split.examples[static_cast<size_t>(i)].world;
  }
  MakeOutputDirectory(o.out);
  agent::FollowSettings follow;
  follow.enabled = !o.no_follow;
  agent::Session session(models, world, follow);
  session.AllowUnknownWords(o.allow_unknown_words);
  render::Renderer renderer;
  const render::RenderOptions ro;
  int image = 0;
  auto show = [&](const std::string& label, int highlighted) {
    const agent::MovePlan& plan = session.plan();
    std::vector<std::string> caption = {label + ": " + session.instruction()};
    for (const auto q : learn::kQuantities)
      for (const auto& s : session.plan().of(q).steps)
        caption.push_back(std::string(learn::QuantityName(q)) + " " + agent::AdviceKindName(s.advice.kind()) +
                          " advice: " + s.advice.text());
    agent::SceneMarks marks;
    marks.source = plan.source.point();
    marks.target = plan.target.point();
    marks.highlighted = highlighted;
    const fs::path p = fs::path(o.out) / ("step" + std::to_string(session.moves()) + "_" + std::to_string(image++) + "_" + label + ".png");
    render::WritePng(p, RenderState(renderer, session.simulator().model(), session.simulator().State(), marks, &plan, caption, ro),
                     {{"Instruction", session.instruction()}});
    return p;
  };
  auto print_prediction = [&] {
    const fs::path img = show("prediction", session.GraspedBlock());
    for (const auto q : learn::kQuantities)
      for (const auto& s : session.plan().of(q).steps)
        if (s.moved && s.advice.kind() == agent::AdviceKind::kRestrictive)
          std::printf("the network's advised %s (%.3f, %.3f, %.3f) was outside the advised region: moved into it\n",
                      learn::QuantityName(q), s.network.x(), s.network.y(), s.network.z());
    std::printf("prediction: ");
    PrintPoint("source", session.plan().source.point());
    std::printf("  ");
    PrintPoint("target", session.plan().target.point());
    std::printf("  image %s\n", img.c_str());
  };
  std::printf("blocks interactive: type an instruction, then advice (\"the target is in the lower left\", \"move it "
              "down\", \"retry\"), \"go\" or \"quit\"\n");
  std::string line;
  while (std::printf("> "), std::fflush(stdout), std::getline(std::cin, line)) {
    const agent::LineKind kind = session.Classify(line);
    try {
      switch (kind) {
        case agent::LineKind::kEmpty: continue;
        case agent::LineKind::kNotText:
          std::printf("not used: this line is not text: %s\n", agent::Session::NotText(line).c_str());
          continue;
        case agent::LineKind::kQuit: std::printf("\n"); return;
        case agent::LineKind::kGo: {
          if (!session.has_instruction()) {
            std::printf("nothing to execute: type an instruction first\n");
            continue;
          }
          const agent::MovePlan plan = session.plan();
          const agent::MoveRecord r = session.Go();
          if (r.physics.placement_found && (r.physics.placement - r.target.prediction).norm() > 1e-9)
            std::printf("placing at (%.3f, %.3f, %.3f): the nearest stable spot inside the advised region\n",
                        r.physics.placement.x(), r.physics.placement.y(), r.physics.placement.z());
          agent::SceneMarks marks;
          marks.source = r.source.prediction;
          marks.target = r.target.prediction;
          marks.highlighted = r.physics.grasped_block;
          const fs::path img = fs::path(o.out) / ("step" + std::to_string(session.moves() - 1) + "_" + std::to_string(image++) + "_after.png");
          render::WritePng(img, RenderState(renderer, session.simulator().model(), session.simulator().State(), marks, &plan,
                                            EpisodeCaption(r, "after"), ro),
                           {{"Instruction", r.instruction}, {"Episode", agent::ToJson(r).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace)}});
          std::printf("executed: block %d came to rest at (%.3f, %.3f, %.3f), %.2f block lengths from the predicted target%s; "
                      "%d block(s) fell; image %s\n",
                      r.physics.grasped_block, r.physics.rest.x(), r.physics.rest.y(), r.physics.rest.z(),
                      r.PlacementErrorVsPrediction(), r.physics.target_clamped ? " (target clamped onto the table)" : "",
                      r.physics.fallen, img.c_str());
          continue;
        }
        case agent::LineKind::kRetry: {
          if (!session.has_instruction()) {
            std::printf("nothing to retry: type an instruction first\n");
            continue;
          }
          const auto a = session.Retry();
          if (!a) {
            std::printf("every quadrant has been tried; give advice or a new instruction\n");
            continue;
          }
          std::printf("retry: self-generated advice \"%s\"\n", a->text().c_str());
          print_prediction();
          continue;
        }
        case agent::LineKind::kRestrictiveAdvice:
        case agent::LineKind::kCorrectiveAdvice: {
          try {
            const agent::Advice& a = session.Advise(line);
            std::printf("understood: %s advice about the %s, read as %s%s\n", agent::AdviceKindName(a.kind()),
                        learn::QuantityName(a.about), a.reading ? a.reading->Describe().c_str() : "it is",
                        a.grounded_text.empty() || a.grounded_text == a.text() ? ""
                                                                               : ("; grounded as \"" + a.grounded_text + "\"").c_str());
          } catch (const std::invalid_argument& e) {
            std::printf("%s; the text was not used\n", e.what());
            continue;
          }
          print_prediction();
          continue;
        }
        case agent::LineKind::kInstruction:
          if (!session.has_instruction() && session.ReadsLikeAdvice(line))
            std::printf("this reads like advice, but there is no instruction yet: taken as the instruction\n");
          else if (session.has_instruction() && session.ReadsLikeAdvice(line))
            std::printf("this reads like an instruction, not advice: taken as a new instruction (the advice so far is dropped)\n");
          session.SetInstruction(line);
          std::printf("instruction: %s (%s)\n", session.instruction().c_str(), session.words().Describe().c_str());
          print_prediction();
          continue;
      }
    } catch (const std::exception& e) {
      std::printf("error: %s\n", e.what());
    }
  }
  std::printf("\n");
}

}  // namespace

void RegisterInteractive(CLI::App* app) {
  auto* cmd = app->add_subcommand("interactive", "A terminal session: instructions, advice, go");
  auto o = std::make_shared<InteractiveOpts>();
  cmd->add_option("--models", o->models, "Model directory (an M5 directory takes advice)")->required();
  cmd->add_option("--scene", o->scene, "Scene file");
  cmd->add_option("--data", o->data, "Data directory");
  AddAllowUnfinished(cmd, &o->allow_unfinished);
  cmd->add_option("--split", o->split, "train, dev or test")->check(CLI::IsMember({"train", "dev", "test"}));
  cmd->add_option("--index", o->index, "Instruction index whose board to start from")->check(NonNegativeNumber());
  cmd->add_option("--out", o->out, "Directory for the images");
  cmd->add_flag("--no-follow", o->no_follow, "Use the network's advised prediction as it is (no FollowRestrictiveAdvice)");
  cmd->add_flag("--allow-unknown-words", o->allow_unknown_words,
                "Run instructions none of whose words the models know (refused otherwise: each gets the same guess)");
  cmd->add_option("--advisor", o->advisor, "A pair that takes no advice (e.g. `train auto`) whose quadrant mass ranks the quadrants \"retry\" tries, in place of the region classifier");
  cmd->add_option("--corrective", o->corrective, "Corrective grounding model for \"move it down\" (default DIR/corrective.blkm)");
  cmd->callback([o] { RunInteractive(*o); });
}

}  // namespace blocks::tools
