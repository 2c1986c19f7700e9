// Images of an episode for the commands that draw them (episode, demo, simulate --images,
// interactive): the agent layer fills the scene, the renderer draws it.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "blocks/agent/episode.h"
#include "blocks/agent/scene.h"
#include "blocks/render/gif.h"
#include "blocks/render/renderer.h"

namespace blocks::tools {

// The caption of an episode: "<label>: instruction", one line per advice sentence, and (with a
// gold move) the source and target errors. The markers' legend is the scene's (EpisodeScene).
std::vector<std::string> EpisodeCaption(const agent::MoveRecord& record, const std::string& label);

struct EpisodeImages {
  render::Image before, after;  // the requested view (top by default), with caption and legend
  render::Image before_other_view, after_other_view;  // the same boards in the other view (perspective beside top), no caption
  // episode.png: before above after, each row the top view beside the perspective view.
  render::Image Sheet() const;
  std::map<std::string, std::string> text;  // PNG text chunks: instruction, advice, the record
};
EpisodeImages RenderEpisode(render::Renderer& renderer, const agent::EpisodeResult& episode,
                            const render::RenderOptions& options);

// The physical execution of a move as an animation: its frames (sim::MoveRecording, from the
// simulator's own steps) drawn in the perspective view at `size` px with the move's marks, at the
// frames' simulated pace (real time); the grasp frame is held kAnimationHoldFirst, the settled
// board kAnimationHoldLast. The caption names the phase (grasp, lift, carry, lower, settle).
inline constexpr int kAnimationHoldFirst = 60;  // cs
inline constexpr int kAnimationHoldLast = 100;  // cs
render::Animation AnimateMove(render::Renderer& renderer, const sim::WorldModel& world_model,
                              const std::vector<sim::MoveFrame>& frames, const agent::MoveRecord& record,
                              const agent::MovePlan* plan, const std::string& label, int size);

// An episode's folder: before.png, after.png, episode.png (side by side), episode.gif when the
// episode kept its frames (agent::Frames::kAnimate), and episode.json (the record, naming its
// images), written whole (WriteFolderAtomically). Returns the record as written.
agent::MoveRecord WriteEpisodeFolder(render::Renderer& renderer, const agent::EpisodeResult& episode,
                                     const render::RenderOptions& options, const std::filesystem::path& dir);

// One board state with the plan's marks (interactive: the prediction before the move).
render::Image RenderState(render::Renderer& renderer, const sim::WorldModel& world_model, const sim::WorldState& state,
                          const agent::SceneMarks& marks, const agent::MovePlan* plan,
                          const std::vector<std::string>& caption, const render::RenderOptions& options);

// A board as it stands, nothing marked (the Python environment's observation image).
render::Image RenderBoard(render::Renderer& renderer, const sim::WorldModel& world_model, const sim::WorldState& state,
                          const render::RenderOptions& options);

}  // namespace blocks::tools
