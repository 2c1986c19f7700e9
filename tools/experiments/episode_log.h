// simulate's episode log, episodes.jsonl: one record per line, appended whole.
#pragma once

#include <filesystem>
#include <vector>

#include "blocks/agent/episode.h"

namespace blocks::tools {

// Reads complete lines as records (none when the file does not exist). A torn last line (an
// interrupted write) is cut off the file when `repair`, else an error; a line that is not a
// record is an error naming FILE:LINE.
std::vector<agent::MoveRecord> ReadEpisodeLog(const std::filesystem::path& file, bool repair);

}  // namespace blocks::tools
