#include "episode_images.h"

#include <cstdio>

#include "blocks/learn/model_io.h"
#include "cli_util.h"

namespace blocks::tools {

std::vector<std::string> EpisodeCaption(const agent::MoveRecord& r, const std::string& label) {
  std::vector<std::string> caption = {label + ": " + r.instruction};
  for (const auto q : learn::kQuantities)
    for (const auto& s : r.of(q).advice) caption.push_back(std::string(learn::QuantityName(q)) + " advice: " + s.text);
  std::string legend = "x = predicted source, o = predicted target";
  if (r.gold) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.2f", r.ModelError(learn::Quantity::kTarget));
    legend += std::string(", squares = gold; target error ") + buf + " bl";
  }
  caption.push_back(legend);
  return caption;
}

render::Image RenderState(render::Renderer& renderer, const sim::WorldModel& world_model, const sim::WorldState& state,
                          const agent::SceneMarks& marks, const agent::MovePlan* plan,
                          const std::vector<std::string>& caption, const render::RenderOptions& options) {
  return renderer.Render(agent::EpisodeScene(world_model, state, marks, plan, caption), options);
}

EpisodeImages RenderEpisode(render::Renderer& renderer, const agent::EpisodeResult& e, const render::RenderOptions& options) {
  const agent::SceneMarks marks = agent::MarksOf(e.record);
  EpisodeImages out;
  out.before = RenderState(renderer, e.world_model, e.before, marks, &e.plan, EpisodeCaption(e.record, "before"), options);
  out.after = RenderState(renderer, e.world_model, e.after, marks, &e.plan, EpisodeCaption(e.record, "after"), options);
  std::string advice;
  for (const auto q : learn::kQuantities)
    for (const auto& s : e.record.of(q).advice) advice += (advice.empty() ? "" : " / ") + s.text;
  out.text = {{"Instruction", e.record.instruction}, {"Advice", advice}, {"Episode", agent::ToJson(e.record).dump()}};
  return out;
}

agent::MoveRecord WriteEpisodeFolder(render::Renderer& renderer, const agent::EpisodeResult& e,
                                     const render::RenderOptions& options, const std::filesystem::path& dir) {
  const EpisodeImages im = RenderEpisode(renderer, e, options);
  agent::MoveRecord r = e.record;
  for (const char* f : {"before.png", "after.png", "episode.png"}) r.images.push_back((dir / f).string());
  WriteFolderAtomically(dir, "episode.json", [&](const std::filesystem::path& tmp) {
    render::WritePng(tmp / "before.png", im.before, im.text);
    render::WritePng(tmp / "after.png", im.after, im.text);
    render::WritePng(tmp / "episode.png", render::SideBySide({im.before, im.after}), im.text);
    learn::WriteFileAtomic(tmp / "episode.json", agent::ToJson(r).dump(2) + "\n");
  });
  return r;
}

}  // namespace blocks::tools
