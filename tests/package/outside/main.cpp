// A program outside the project, built against the installed package. Each library is used for
// real and its result checked, so a wrong answer fails the test too, not only a missing header
// or library.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <map>
#include <string>

#include <Eigen/Core>

#include "blocks/agent/convert.h"
#include "blocks/agent/scene.h"
#include "blocks/learn/baseline.h"
#include "blocks/learn/metric.h"
#include "blocks/render/renderer.h"
#include "blocks/sim/simulator.h"

namespace {

int failures = 0;

void Check(bool ok, const std::string& what) {
  std::printf("%s: %s\n", ok ? "ok" : "FAILED", what.c_str());
  failures += ok ? 0 : 1;
}

}  // namespace

int main() try {
  using namespace blocks;

  // learn: two block sides apart is a distance of 2 (in block lengths).
  const double d = learn::BlockDistance(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(2 * learn::kBlockSide, 0, 0));
  Check(std::abs(d - 2.0) < 1e-12, "learn::BlockDistance = " + std::to_string(d));

  // sim: the block at x = 0.3 is put on the one at x = -0.3; a third stands aside.
  const sim::WorldModel model;
  const double s = model.block_side;
  sim::Simulator simulator(model, {{-0.3, s / 2, 0}, {0.3, s / 2, 0}, {0.3, s / 2, 0.4}});
  const sim::MoveResult move = simulator.ExecuteMove({{0.3, s / 2, 0}, {-0.3, s, 0}});
  const sim::Vec3 rest = move.rest_position;
  Check(move.moved_block == 1 && move.settled && move.fallen == 0 && std::abs(rest.x + 0.3) < 0.01 &&
            std::abs(rest.y - 1.5 * s) < 0.01 && std::abs(rest.z) < 0.01,
        "sim::Simulator stacks the block, at rest at (" + std::to_string(rest.x) + ", " + std::to_string(rest.y) +
            ", " + std::to_string(rest.z) + ")");

  // agent: the board as learn/ sees it, and the episode's render scene.
  const sim::WorldState state = simulator.State();
  const learn::World world = agent::WorldFromState(state);
  Check(world.num_blocks == 3 && learn::BlockDistance(world.xyz.col(1), agent::FromSim(rest)) < 1e-9,
        "agent::WorldFromState");
  // An example as the library builds it: its Eigen members laid out as this program sees them
  // (the package's targets pin the Eigen alignment the library was built with, whatever this
  // program's -march; without that the string after them is garbage).
  const learn::Example example = learn::ExampleFor(world, "move the block on the right");
  Check(example.world.num_blocks == 3 && example.instruction == "move the block on the right" &&
            example.task == "(interactive)" && example.world.xyz.col(2) == world.xyz.col(2),
        "learn::ExampleFor");
  agent::SceneMarks marks;  // the predicted points at the origin, clear of the blocks
  marks.highlighted = move.moved_block;
  const render::Scene scene = agent::EpisodeScene(model, state, marks, nullptr, {"outside the project"});
  Check(scene.blocks.size() == 3 && scene.labels.size() == 1 && scene.labels[0].text == "2" &&
            scene.caption.size() == 1 && !scene.markers.empty(),
        "agent::EpisodeScene (a stack of 2)");

  // render: the block aside in its palette colour at its pixel of the top view (x in [-e, e] to
  // columns, z in [e, -e] to rows, e = 1.02 * the table's half extent); and the PNG.
  render::Renderer renderer;
  const render::RenderOptions options;
  const render::Image image = renderer.Render(scene, options);
  const double e = 1.02 * model.table_half_extent;
  const sim::Vec3 aside = state.blocks[2].position;
  const int px = static_cast<int>((aside.x + e) / (2 * e) * options.width);
  const int py = static_cast<int>((e - aside.z) / (2 * e) * options.height);
  const auto pixel = image.At(px, py);
  const render::Rgb want = render::PaletteColour(2);
  double off = 0;
  for (int c = 0; c < 3; ++c) off = std::max(off, std::abs(pixel[c] / 255.0 - want[c]));
  Check(image.width == options.width && image.height > options.height && off < 0.25,
        "render::Renderer draws the block aside at (" + std::to_string(px) + ", " + std::to_string(py) +
            "), colour off by " + std::to_string(off));
  render::WritePng("outside.png", image, {{"Source", "outside"}});
  std::map<std::string, std::string> text;
  const render::Image back = render::ReadPng("outside.png", &text);
  Check(back.rgba == image.rgba && text["Source"] == "outside", "render::WritePng and ReadPng");

  if (failures > 0) {
    std::printf("%d checks failed\n", failures);
    return 1;
  }
  std::printf("all checks passed\n");
  return 0;
} catch (const std::exception& ex) {
  std::printf("FAILED: %s\n", ex.what());
  return 1;
}
