// One instruction of the corpus as an episode, through the installed package: the corpus's board
// and instruction (learn), a model pair's plan with the advice given (agent), the move executed in
// physics (sim), the board after it drawn with the predicted and gold points (render), and the
// episode's record written as `blocks episode` writes it (its episode.json).
//
//   episode --models DIR [--data DIR] [--split test] [--index 0] [--advice TEXT] [--allow-unfinished] --out DIR
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <optional>
#include <stdexcept>
#include <string>

#include "blocks/agent/episode.h"
#include "blocks/agent/models.h"
#include "blocks/agent/scene.h"
#include "blocks/learn/data.h"
#include "blocks/render/renderer.h"

namespace {

namespace fs = std::filesystem;

struct Options {
  fs::path models, out;
  std::optional<fs::path> data;
  std::string split = "test", advice;
  int index = 0;
  bool allow_unfinished = false;
};

Options Parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw std::invalid_argument(arg + " needs a value");
      return argv[++i];
    };
    if (arg == "--models") o.models = value();
    else if (arg == "--out") o.out = value();
    else if (arg == "--data") o.data = value();
    else if (arg == "--split") o.split = value();
    else if (arg == "--index") o.index = std::stoi(value());
    else if (arg == "--advice") o.advice = value();
    else if (arg == "--allow-unfinished") o.allow_unfinished = true;
    else throw std::invalid_argument("unknown option " + arg);
  }
  if (o.models.empty() || o.out.empty()) throw std::invalid_argument("--models DIR and --out DIR are required");
  return o;
}

}  // namespace

int main(int argc, char** argv) try {
  using namespace blocks;
  const Options o = Parse(argc, argv);

  // learn: a split of the corpus, checked against its SHA256SUMS, found where the program looks
  // (--data, $BLOCKS_DATA, ./data, ../shared/data/bisk2016).
  const learn::Split split = learn::LoadSplit(learn::FindDataDir(o.data), o.split);
  if (o.index < 0 || o.index >= static_cast<int>(split.examples.size()))
    throw std::invalid_argument("--index outside the " + o.split + " split");
  const learn::Example& example = split.examples[static_cast<size_t>(o.index)];

  // agent: the model folder's networks, predictors and grounding models, loaded once.
  agent::LoadOptions load;
  load.allow_unfinished = o.allow_unfinished;
  const agent::ModelSet models = agent::ModelSet::Load(o.models, load);
  // The same refusal as the program's: text none of whose words the networks know.
  const agent::InstructionWords words = agent::CheckInstructionWords(models, example.instruction, false);

  // agent + sim: the board, the instruction and its gold move, the advice; planned (the network,
  // the advice read by the grounding model and followed) and executed in a fresh simulator.
  agent::EpisodeRequest request;
  request.world = example.world;
  request.context = agent::ContextOf(example, o.split, o.index);
  if (!o.advice.empty()) {
    agent::GivenAdvice advice;
    advice.text.text = o.advice;
    advice.text.kind = agent::KindOfText(o.advice);  // restrictive or corrective, from its words
    request.advice.push_back(advice);
  }
  const agent::EpisodeResult episode = agent::RunEpisode(models, request, agent::FollowSettings{});
  const agent::MoveRecord& record = episode.record;

  // render: the board after the move with the record's marks (predicted, gold, the grasped block,
  // the advice's region), offscreen, to PNG.
  fs::create_directories(o.out);
  render::Renderer renderer;
  const render::Scene scene =
      agent::EpisodeScene(episode.world_model, episode.after, agent::MarksOf(record), &episode.plan, {record.instruction});
  render::WritePng(o.out / "after.png", renderer.Render(scene, render::RenderOptions{}), {{"Source", "examples/episode"}});

  // The record, as the program writes it (agent/record.cpp is its one writer).
  std::ofstream(o.out / "episode.json") << agent::ToJson(record).dump(2, ' ', false, nlohmann::json::error_handler_t::replace)
                                          << "\n";
  std::printf("%s: %s\n", record.name.c_str(), record.instruction.c_str());
  std::printf("instruction: %s\n", words.Describe().c_str());
  std::printf("source error %.3f, target error %.3f, placement vs gold %.3f block lengths; settled: %s\n",
              record.ModelError(learn::Quantity::kSource), record.ModelError(learn::Quantity::kTarget),
              record.PlacementErrorVsGold(), record.physics.settled ? "yes" : "no");
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "episode: %s\n", e.what());
  return 2;
}
