// `blocks interactive`: a terminal session. Type an instruction to see the prediction (and a
// freshly rendered image); type restrictive advice ("the target is in the lower left") to see the
// advised prediction, corrective advice ("move it down") to shift it, or "retry" for the next most
// likely quadrant; "go" executes the move in physics and renders the result; "quit" ends.
// Reads standard input line by line, so a script can drive it.
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <optional>

#include "blocks/sim/simulator.h"
#include "commands.h"
#include "convert.h"
#include "episode.h"
#include "scene_file.h"

namespace blocks::tools {

namespace fs = std::filesystem;

namespace {

struct InteractiveOpts {
  std::string models, scene, data, split = "test", out = "out/interactive";
  std::string corrective;
  int index = -1;
  bool no_follow = false;
};

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t\r\n") - b + 1);
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

void RunInteractive(const InteractiveOpts& o) {
  const ModelPair models = LoadModelPair(o.models);
  const AdviceContext advice = LoadAdvice(models);
  learn::World world;
  if (!o.scene.empty()) {
    world = WorldFromScene(LoadSceneFile(o.scene));
  } else {
    const learn::Split split = learn::LoadSplit(ResolveData(o.data), o.split);
    const int i = o.index < 0 ? 0 : o.index;
    if (i >= static_cast<int>(split.examples.size())) throw std::invalid_argument("--index outside the split");
    world = split.examples[static_cast<size_t>(i)].world;
  }
  fs::create_directories(o.out);
  if (!fs::is_directory(o.out)) throw std::runtime_error(o.out + ": cannot create output directory");
  const learn::BaselinePredictor ps(models.source, InteractiveThreads()), pt(models.target, InteractiveThreads());
  sim::Simulator simulator(sim::WorldModel{}, ToSimPositions(world));
  simulator.Settle();
  render::Renderer renderer;
  const render::RenderOptions ro;
  const std::unique_ptr<learn::GroundingModel> corrective = LoadCorrective(models, o.corrective);
  std::string instruction, advice_text;
  std::vector<std::string> corrections;    // corrective advice, applied in order after the prediction
  std::vector<learn::RegionName> tried;    // retry: quadrants already rejected or tried
  Eigen::Vector3d src = Eigen::Vector3d::Zero(), tgt = Eigen::Vector3d::Zero();
  bool have_prediction = false;
  int step = 0, image = 0;
  auto show = [&](const std::string& label, const sim::WorldState& st, int highlighted) {
    std::vector<std::string> caption = {label + ": " + instruction};
    if (!advice_text.empty()) caption.push_back("advice: " + advice_text);
    for (const auto& c : corrections) caption.push_back("correction: " + c);
    const fs::path p = fs::path(o.out) / ("step" + std::to_string(step) + "_" + std::to_string(image++) + "_" + label + ".png");
    render::WritePng(p, renderer.Render(EpisodeScene(simulator.model(), st, highlighted, src, tgt, std::nullopt, std::nullopt,
                                                     advice.grounding.get(), advice_text, caption),
                                        ro),
                     {{"Instruction", instruction}, {"Advice", advice_text}});
    return p;
  };
  auto predict = [&] {
    const learn::World w = WorldFromState(simulator.State());
    src = ps.Predict(w, instruction);
    tgt = pt.Predict(w, instruction);
    if (!advice_text.empty()) {
      const bool about_source = AdviceIsAboutSource(advice_text);
      const AdvisedPrediction a = PredictWithAdvice(about_source ? ps : pt, *advice.setup, w, instruction, advice_text,
                                                    o.no_follow ? nullptr : advice.grounding.get());
      (about_source ? src : tgt) = a.point;
      if (a.moved)
        std::printf("the network's advised %s (%.3f, %.3f, %.3f) was outside the advised region: moved into it\n",
                    about_source ? "source" : "target", a.network.x(), a.network.y(), a.network.z());
    }
    for (const auto& c : corrections) {
      Eigen::Vector3d& p = AdviceIsAboutSource(c) ? src : tgt;
      p = learn::Ground(*corrective, c, p).corrected;
    }
    have_prediction = true;
    const fs::path img = show("prediction", simulator.State(), simulator.ChooseSourceBlock(ToSim(src)));
    std::printf("prediction: source (%.3f, %.3f, %.3f)  target (%.3f, %.3f, %.3f)  image %s\n", src.x(), src.y(), src.z(),
                tgt.x(), tgt.y(), tgt.z(), img.c_str());
  };
  std::printf("blocks interactive: type an instruction, then advice (\"the target is in the lower left\", \"move it "
              "down\", \"retry\"), \"go\" or \"quit\"\n");
  std::string line;
  while (std::printf("> "), std::fflush(stdout), std::getline(std::cin, line)) {
    const std::string text = Trim(line);
    const std::string cmd = Lower(text);
    if (text.empty()) continue;
    try {
      if (cmd == "quit" || cmd == "exit") break;
      if (cmd == "go") {
        if (!have_prediction) {
          std::printf("nothing to execute: type an instruction first\n");
          continue;
        }
        Eigen::Vector3d place = tgt;
        if (!advice_text.empty() && !o.no_follow && advice.grounding && !AdviceIsAboutSource(advice_text)) {
          const auto found = StablePlacementInAdvice(simulator, simulator.ChooseSourceBlock(ToSim(src)), tgt,
                                                     *advice.grounding, advice_text);
          if (found && (*found - tgt).norm() > 1e-9) {
            place = *found;
            std::printf("placing at (%.3f, %.3f, %.3f): the nearest stable spot inside the advised region\n", place.x(),
                        place.y(), place.z());
          }
        }
        const sim::MoveResult m = simulator.ExecuteMove({ToSim(src), ToSim(place)});
        const Eigen::Vector3d rest = FromSim(m.rest_position);
        const fs::path img = show("after", simulator.State(), m.moved_block);
        std::printf("executed: block %d came to rest at (%.3f, %.3f, %.3f), %.2f block lengths from the predicted target%s; "
                    "%d block(s) fell; image %s\n",
                    m.moved_block, rest.x(), rest.y(), rest.z(), learn::BlockDistance(rest, tgt),
                    m.target_clamped ? " (target clamped onto the table)" : "", m.fallen, img.c_str());
        ++step;
        have_prediction = false;
        advice_text.clear();
        corrections.clear();
        tried.clear();
        instruction.clear();
        continue;
      }
      if (cmd == "retry") {
        // The retry protocol: the current target region is wrong; self-generate restrictive advice
        // for the next most likely quadrant (learn::RankQuadrants) and predict with it.
        if (!have_prediction) {
          std::printf("nothing to retry: type an instruction first\n");
        } else if (!advice.setup) {
          std::printf("these models take no advice (train advice --protocol M5); \"retry\" needs them\n");
        } else {
          const learn::World w = WorldFromState(simulator.State());
          if (tried.empty()) tried.push_back(learn::QuadrantOf(tgt));
          std::optional<learn::RegionName> next;
          for (const auto& [q, mass] : learn::RankQuadrants(w, pt.PredictBreakdown(w, instruction)))
            if (!next && std::find(tried.begin(), tried.end(), q) == tried.end()) next = q;
          if (!next) {
            std::printf("every quadrant has been tried; give advice or a new instruction\n");
          } else {
            tried.push_back(*next);
            advice_text = std::string("The target is in the ") + learn::RegionPhrase(*next) + ".";
            corrections.clear();
            std::printf("retry: self-generated advice \"%s\"\n", advice_text.c_str());
            predict();
          }
        }
        continue;
      }
      // Advice is a short sentence the grounding model understands, given after an instruction.
      const bool short_text = learn::Tokenize(text).size() <= 10;
      if (have_prediction && short_text && learn::IsCorrectiveAdvice(text)) {
        if (!corrective) {
          std::printf("corrective advice needs a corrective grounding model (blocks train grounding --kind corrective, "
                      "then --corrective FILE or DIR/corrective.blkm); the text was not used\n");
          continue;
        }
        const auto g = learn::Ground(*corrective, text, AdviceIsAboutSource(text) ? src : tgt);
        if (g.understood) {
          corrections.push_back(text);
          predict();
        } else {
          std::printf("advice not understood (%s); the text was not used\n", g.reason.c_str());
        }
        continue;
      }
      if (have_prediction && short_text && advice.grounding) {
        const auto g = learn::Ground(*advice.grounding, text, AdviceIsAboutSource(text) ? src : tgt);
        if (g.understood) {
          advice_text = text;
          corrections.clear();  // they were relative to the previous prediction
          predict();
          continue;
        }
        if (cmd.find("move") == std::string::npos || learn::Tokenize(text).size() <= 3) {
          std::printf("advice not understood (%s); type a new instruction, restrictive advice, \"go\" or \"quit\"\n",
                      g.reason.c_str());
          continue;
        }
      } else if (have_prediction && short_text && !advice.setup &&
                 (cmd.rfind("the target", 0) == 0 || cmd.rfind("in the", 0) == 0 || cmd.rfind("move it", 0) == 0)) {
        std::printf("these models take no advice (train advice --protocol M5); the text was not used\n");
        continue;
      }
      instruction = text;
      advice_text.clear();
      corrections.clear();
      tried.clear();
      predict();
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
  cmd->add_option("--split", o->split, "train, dev or test")->check(CLI::IsMember({"train", "dev", "test"}));
  cmd->add_option("--index", o->index, "Instruction index whose board to start from")->check(CLI::NonNegativeNumber);
  cmd->add_option("--out", o->out, "Directory for the images");
  cmd->add_flag("--no-follow", o->no_follow, "Use the network's advised prediction as it is (no FollowRestrictiveAdvice)");
  cmd->add_option("--corrective", o->corrective, "Corrective grounding model for \"move it down\" (default DIR/corrective.blkm)");
  cmd->callback([o] { RunInteractive(*o); });
}

}  // namespace blocks::tools
