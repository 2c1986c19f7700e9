#include "experiments/episode_log.h"

#include <fstream>
#include <sstream>
#include <stdexcept>

#include "blocks/learn/json_strict.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

std::vector<agent::MoveRecord> ReadEpisodeLog(const fs::path& file, bool repair) {
  std::vector<agent::MoveRecord> out;
  if (!fs::exists(file)) return out;
  std::ifstream in(file, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  size_t pos = 0, good = 0;
  int line = 0;
  while (pos < text.size()) {
    const size_t end = text.find('\n', pos);
    ++line;
    if (end == std::string::npos) break;  // torn line
    try {
      out.push_back(agent::MoveRecordFromJson(learn::ParseJsonStrict(std::string_view(text).substr(pos, end - pos))));
    } catch (const std::exception& e) {
      throw std::runtime_error(file.string() + ":" + std::to_string(line) + ": not an episode record: " + e.what());
    }
    pos = end + 1;
    good = pos;
  }
  if (good < text.size()) {
    if (!repair) throw std::runtime_error(file.string() + ": ends in a torn line (re-run simulate to repair it)");
    fs::resize_file(file, good);
  }
  return out;
}

}  // namespace blocks::tools
