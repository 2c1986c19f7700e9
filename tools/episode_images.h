// Images of an episode for the commands that draw them (episode, demo, simulate --images,
// interactive): the agent layer fills the scene, the renderer draws it.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "blocks/agent/episode.h"
#include "blocks/agent/scene.h"
#include "blocks/render/renderer.h"

namespace blocks::tools {

// The caption of an episode: "<label>: instruction", one line per advice sentence, and (with a
// gold move) the legend with the target error.
std::vector<std::string> EpisodeCaption(const agent::MoveRecord& record, const std::string& label);

struct EpisodeImages {
  render::Image before, after;
  std::map<std::string, std::string> text;  // PNG text chunks: instruction, advice, the record
};
EpisodeImages RenderEpisode(render::Renderer& renderer, const agent::EpisodeResult& episode,
                            const render::RenderOptions& options);

// An episode's folder: before.png, after.png, episode.png (side by side) and episode.json (the
// record, naming its images), written whole (WriteFolderAtomically). Returns the record as written.
agent::MoveRecord WriteEpisodeFolder(render::Renderer& renderer, const agent::EpisodeResult& episode,
                                     const render::RenderOptions& options, const std::filesystem::path& dir);

// One board state with the plan's marks (interactive: the prediction before the move).
render::Image RenderState(render::Renderer& renderer, const sim::WorldModel& world_model, const sim::WorldState& state,
                          const agent::SceneMarks& marks, const agent::MovePlan* plan,
                          const std::vector<std::string>& caption, const render::RenderOptions& options);

}  // namespace blocks::tools
