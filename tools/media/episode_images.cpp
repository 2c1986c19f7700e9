#include "media/episode_images.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "blocks/learn/model_io.h"
#include "blocks/sim/render_scene.h"
#include "common/files.h"

namespace blocks::tools {

std::vector<std::string> EpisodeCaption(const agent::MoveRecord& r, const std::string& label) {
  std::vector<std::string> caption = {label + ": " + r.instruction};
  for (const auto q : learn::kQuantities)
    for (const auto& s : r.of(q).advice) caption.push_back(std::string(learn::QuantityName(q)) + " advice: " + s.text);
  if (r.gold) {  // the markers' legend is drawn by the renderer (agent::EpisodeScene fills it)
    char buf[96];
    std::snprintf(buf, sizeof buf, "source error %.2f, target error %.2f block lengths", r.ModelError(learn::Quantity::kSource),
                  r.ModelError(learn::Quantity::kTarget));
    caption.push_back(buf);
  }
  return caption;
}

render::Image RenderState(render::Renderer& renderer, const sim::WorldModel& world_model, const sim::WorldState& state,
                          const agent::SceneMarks& marks, const agent::MovePlan* plan,
                          const std::vector<std::string>& caption, const render::RenderOptions& options) {
  return renderer.Render(agent::EpisodeScene(world_model, state, marks, plan, caption), options);
}

render::Image RenderBoard(render::Renderer& renderer, const sim::WorldModel& world_model, const sim::WorldState& state,
                          const render::RenderOptions& options) {
  render::Scene scene;
  sim::FillRenderScene(world_model, state, -1, &scene);
  return renderer.Render(scene, options);
}

EpisodeImages RenderEpisode(render::Renderer& renderer, const agent::EpisodeResult& e, const render::RenderOptions& options) {
  const agent::SceneMarks marks = agent::MarksOf(e.record);
  // One scene for the four images: its marks and advice regions (the grounding model evaluated
  // on a grid) are the same; only the blocks, the caption and the legend change.
  render::Scene sc = agent::EpisodeScene(e.world_model, e.before, marks, &e.plan, {});
  const std::vector<render::LegendEntry> legend = sc.legend;
  auto draw = [&](const sim::WorldState& state, std::vector<std::string> caption, const render::RenderOptions& o) {
    sim::FillRenderScene(e.world_model, state, marks.highlighted, &sc);
    // The legend goes with the caption; the view beside the captioned one has neither.
    sc.legend = caption.empty() ? std::vector<render::LegendEntry>{} : legend;
    sc.caption = std::move(caption);
    return renderer.Render(sc, o);
  };
  render::RenderOptions po = options;
  po.view = options.view == render::View::kTop ? render::View::kPerspective : render::View::kTop;
  EpisodeImages out;
  out.before = draw(e.before, EpisodeCaption(e.record, "before"), options);
  out.after = draw(e.after, EpisodeCaption(e.record, "after"), options);
  out.before_other_view = draw(e.before, {}, po);
  out.after_other_view = draw(e.after, {}, po);
  std::string advice;
  for (const auto q : learn::kQuantities)
    for (const auto& s : e.record.of(q).advice) advice += (advice.empty() ? "" : " / ") + s.text;
  out.text = {{"Instruction", e.record.instruction}, {"Advice", advice}, {"Episode", agent::ToJson(e.record).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace)}};
  return out;
}

render::Animation AnimateMove(render::Renderer& renderer, const sim::WorldModel& world_model,
                              const std::vector<sim::MoveFrame>& frames, const agent::MoveRecord& record,
                              const agent::MovePlan* plan, const std::string& label, int size) {
  if (frames.empty()) throw std::invalid_argument(record.name + ": the move kept no frames to animate");
  render::RenderOptions ro;
  ro.width = ro.height = size;
  ro.view = render::View::kPerspective;
  const agent::SceneMarks marks = agent::MarksOf(record);
  // The marks and advice regions are built once; each frame refills only the blocks.
  render::Scene sc = agent::EpisodeScene(world_model, frames[0].state, marks, plan, {});
  render::Animation a;
  for (size_t i = 0; i < frames.size(); ++i) {
    sim::FillRenderScene(world_model, frames[i].state, marks.highlighted, &sc);
    sc.caption = {label + ": " + record.instruction, std::string("phase: ") + sim::MovePhaseName(frames[i].phase)};
    a.frames.push_back(renderer.Render(sc, ro));
    // Each frame is shown until the next one's simulated time.
    const double dt = i + 1 < frames.size() ? frames[i + 1].state.time - frames[i].state.time : 0.0;
    a.delays_cs.push_back(std::max(2, static_cast<int>(std::lround(100 * dt))));
  }
  a.delays_cs.front() = std::max(a.delays_cs.front(), kAnimationHoldFirst);
  a.delays_cs.back() = kAnimationHoldLast;
  return a;
}

render::Image EpisodeImages::Sheet() const {
  return render::Stacked({render::SideBySide({before, before_other_view}), render::SideBySide({after, after_other_view})});
}

agent::MoveRecord WriteEpisodeFolder(render::Renderer& renderer, const agent::EpisodeResult& e,
                                     const render::RenderOptions& options, const std::filesystem::path& dir) {
  const EpisodeImages im = RenderEpisode(renderer, e, options);
  agent::MoveRecord r = e.record;
  for (const char* f : {"before.png", "after.png", "episode.png"}) r.images.push_back((dir / f).string());
  if (!e.frames.empty()) r.images.push_back((dir / "episode.gif").string());
  WriteFolderAtomically(dir, "episode.json", [&](const std::filesystem::path& tmp) {
    if (!e.frames.empty())
      render::WriteGif(tmp / "episode.gif", AnimateMove(renderer, e.world_model, e.frames, e.record, &e.plan, "episode",
                                                        std::max(options.width, options.height)));
    render::WritePng(tmp / "before.png", im.before, im.text);
    render::WritePng(tmp / "after.png", im.after, im.text);
    render::WritePng(tmp / "episode.png", im.Sheet(), im.text);
    learn::WriteFileAtomic(tmp / "episode.json", agent::ToJson(r).dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  });
  return r;
}

}  // namespace blocks::tools
