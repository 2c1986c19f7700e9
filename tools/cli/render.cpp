// `blocks render`: one board state to PNG; `blocks scene export`: a dataset state to a scene
// file; `blocks bench render`: milliseconds per image.
#include <chrono>
#include <cstdio>
#include <vector>
#include <nlohmann/json.hpp>

#include "blocks/render/renderer.h"
#include "blocks/sim/render_scene.h"
#include "blocks/sim/simulator.h"
#include "common/files.h"
#include "blocks/learn/model_io.h"
#include "common/util.h"
#include "cli/commands.h"
#include "media/scene_file.h"

namespace blocks::tools {

namespace fs = std::filesystem;

namespace {

struct SceneSource {
  std::string scene_file;
  std::string data;
  std::string split = "dev";
  int index = -1;
};

SceneFile LoadSource(const SceneSource& s) {
  if (!s.scene_file.empty()) {
    if (s.index >= 0) throw std::invalid_argument("give either --scene or --split/--index, not both");
    return LoadSceneFile(s.scene_file);
  }
  if (s.index < 0) throw std::invalid_argument("give --scene FILE or --split S --index N");
  const learn::Split split = learn::LoadSplit(ResolveData(s.data), s.split);
  if (s.index >= static_cast<int>(split.examples.size()))
    throw std::invalid_argument("--index " + std::to_string(s.index) + " outside the " + s.split + " split (0.." +
                                std::to_string(split.examples.size() - 1) + ")");
  return SceneFromExample(split.examples[static_cast<size_t>(s.index)]);
}

void AddSourceOptions(CLI::App* cmd, SceneSource* s) {
  cmd->add_option("--scene", s->scene_file, "Scene file (scenes/README.md)");
  cmd->add_option("--data", s->data, "Data directory");
  cmd->add_option("--split", s->split, "train, dev or test")->check(CLI::IsMember({"train", "dev", "test"}));
  cmd->add_option("--index", s->index, "Instruction index in the split")->check(NonNegativeNumber());
}

render::Scene MakeScene(const SceneFile& sf) {
  std::vector<sim::Vec3> positions;
  for (const auto& b : sf.blocks) positions.push_back({b[0], b[1], b[2]});
  // The board the simulator would accept (no overlaps, on the table), as `episode` checks it.
  try {
    sim::ValidateBlocks(sim::WorldModel{}, positions);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument((sf.name.empty() ? std::string("scene") : sf.name) + ": " + e.what());
  }
  render::Scene scene;
  sim::FillRenderScene(sim::WorldModel{}, sim::StateFromPositions(positions), -1, &scene);
  for (size_t i = 0; i < sf.colours.size() && i < scene.blocks.size(); ++i)
    if (sf.colours[i]) scene.blocks[i].colour = *sf.colours[i];
  if (!sf.instructions.empty()) {
    const auto& ins = sf.instructions.front();
    scene.caption.push_back(ins.text);
    if (ins.source) scene.markers.push_back({render::MarkerShape::kSquare, *ins.source, {0.1f, 0.1f, 0.1f}, 0.1524});
    if (ins.target) scene.markers.push_back({render::MarkerShape::kSquare, *ins.target, {0.85f, 0.1f, 0.1f}, 0.1524});
  }
  return scene;
}

struct RenderOpts {
  SceneSource source;
  std::string view = "top";
  std::string out;
  int width = 512, height = 512;
};

// A render's folder holds one render's files: render.json (what was drawn) and its views' PNGs.
// It is written whole and replaces an earlier render's folder (WriteFolderAtomically), so a view
// of another board never stays beside this one; a folder of anything else is refused, not emptied.
void RunRender(const RenderOpts& o) {
  const SceneFile sf = LoadSource(o.source);
  render::Renderer renderer;
  const render::Scene scene = MakeScene(sf);
  std::vector<std::string> views = o.view == "both" ? std::vector<std::string>{"top", "perspective"} : std::vector<std::string>{o.view};
  std::map<std::string, std::string> text = {{"Title", sf.name}};
  if (!sf.instructions.empty()) text["Instruction"] = sf.instructions.front().text;
  nlohmann::json record = {{"kind", "render"}, {"views", views}, {"width", o.width}, {"height", o.height}};
  if (!o.source.scene_file.empty())
    record["scene"] = o.source.scene_file;
  else
    record.update({{"split", o.source.split}, {"index", o.source.index}});
  std::vector<std::string> wrote;
  WriteFolderAtomically(o.out, "render.json", [&](const fs::path& tmp) {
    for (const auto& v : views) {
      render::RenderOptions ro;
      ro.width = o.width;
      ro.height = o.height;
      ro.view = v == "top" ? render::View::kTop : render::View::kPerspective;
      render::WritePng(tmp / (v + ".png"), renderer.Render(scene, ro), text);
      wrote.push_back((fs::path(o.out) / (v + ".png")).string());
    }
    learn::WriteFileAtomic(tmp / "render.json", record.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  });
  for (const std::string& p : wrote) std::printf("wrote %s\n", p.c_str());
}

struct ExportOpts {
  SceneSource source;
  std::string out;
};

struct BenchOpts {
  int images = 200;
  int width = 512, height = 512;
  std::string data;
};

void RunBenchRender(const BenchOpts& o) {
  const learn::Split dev = learn::LoadSplit(ResolveData(o.data), "dev");
  render::Renderer renderer;
  render::RenderOptions ro;
  ro.width = o.width;
  ro.height = o.height;
  for (const auto view : {render::View::kTop, render::View::kPerspective}) {
    ro.view = view;
    renderer.Render(MakeScene(SceneFromExample(dev.examples[0])), ro);  // warm-up (llvmpipe compiles shaders)
    double render_s = 0, png_s = 0, handover_s = 0, round_trip_s = 0;
    std::vector<uint8_t> rgb;
    for (int i = 0; i < o.images; ++i) {
      const render::Scene scene = MakeScene(SceneFromExample(dev.examples[static_cast<size_t>(i) % dev.examples.size()]));
      const auto t0 = std::chrono::steady_clock::now();
      const render::Image img = renderer.Render(scene, ro);
      const auto t1 = std::chrono::steady_clock::now();
      render::WritePng("/tmp/blocks_bench_render.png", img, {{"Instruction", scene.caption.empty() ? "" : scene.caption[0]}});
      const auto t2 = std::chrono::steady_clock::now();
      // Handing the image over: its RGB bytes as the Python package copies them, against the
      // PNG round trip a caller would otherwise make (write, then read back).
      rgb.resize(static_cast<size_t>(img.width) * static_cast<size_t>(img.height) * 3);  // the caption strip adds rows
      render::ToRgb(img, rgb.data());
      const auto t3 = std::chrono::steady_clock::now();
      const render::Image back = render::ReadPng("/tmp/blocks_bench_render.png");
      const auto t4 = std::chrono::steady_clock::now();
      render_s += std::chrono::duration<double>(t1 - t0).count();
      png_s += std::chrono::duration<double>(t2 - t1).count();
      handover_s += std::chrono::duration<double>(t3 - t2).count();
      round_trip_s += std::chrono::duration<double>(t4 - t3).count() + std::chrono::duration<double>(t2 - t1).count();
      if (back.rgba != img.rgba) throw std::runtime_error("bench render: the PNG did not read back to the image");
    }
    std::printf("%s view %dx%d, context reused, %d images: %.2f ms render + %.2f ms PNG = %.2f ms per image; hand-over as RGB "
                "%.3f ms vs PNG write + read %.2f ms (%.0fx)\n",
                view == render::View::kTop ? "top" : "perspective", o.width, o.height, o.images, 1e3 * render_s / o.images,
                1e3 * png_s / o.images, 1e3 * (render_s + png_s) / o.images, 1e3 * handover_s / o.images,
                1e3 * round_trip_s / o.images, round_trip_s / handover_s);
  }
  fs::remove("/tmp/blocks_bench_render.png");
}

}  // namespace

void RegisterRender(CLI::App* app) {
  auto* cmd = app->add_subcommand("render", "Render one board state to PNG (offscreen, no display)");
  auto o = std::make_shared<RenderOpts>();
  AddSourceOptions(cmd, &o->source);
  cmd->add_option("--view", o->view, "top, perspective or both")->check(CLI::IsMember({"top", "perspective", "both"}));
  cmd->add_option("--out", o->out,
                  "Output folder: new, empty or an earlier render's (replaced whole: render.json and this render's views only)")
      ->required();
  cmd->add_option("--width", o->width, "Width in px");
  cmd->add_option("--height", o->height, "Height in px (the caption strip is added below)");
  cmd->callback([o] { RunRender(*o); });

  auto* scene = app->add_subcommand("scene", "Scene files");
  scene->require_subcommand(1);
  auto* ex = scene->add_subcommand("export", "Write a dataset state (and its instruction, gold move) as a scene file");
  auto e = std::make_shared<ExportOpts>();
  AddSourceOptions(ex, &e->source);
  ex->add_option("--out", e->out, "Scene file to write")->required();
  ex->callback([e] {
    SaveSceneFile(e->out, LoadSource(e->source));
    std::printf("wrote %s\n", e->out.c_str());
  });
}

void RegisterBenchRender(CLI::App* bench) {
  auto* cmd = bench->add_subcommand("render", "Milliseconds per image with the GL context reused");
  auto o = std::make_shared<BenchOpts>();
  cmd->add_option("--images", o->images, "Images per view")->check(PositiveNumber());
  cmd->add_option("--width", o->width, "Width in px");
  cmd->add_option("--height", o->height, "Height in px");
  cmd->add_option("--data", o->data, "Data directory");
  cmd->callback([o] { RunBenchRender(*o); });
}

}  // namespace blocks::tools
