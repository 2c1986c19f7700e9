#include "blocks/agent/json_strict.h"

#include <set>
#include <stdexcept>
#include <vector>

namespace blocks::agent {

nlohmann::json ParseJsonStrict(const std::string& text) {
  using nlohmann::json;
  std::vector<std::set<std::string>> keys;  // one set per open object
  std::string duplicate;
  const json::parser_callback_t check = [&](int, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start: keys.emplace_back(); break;
      case json::parse_event_t::object_end: keys.pop_back(); break;
      case json::parse_event_t::key:
        if (!keys.back().insert(parsed.get<std::string>()).second && duplicate.empty()) duplicate = parsed.get<std::string>();
        break;
      default: break;
    }
    return true;
  };
  json j;
  try {
    j = json::parse(text, check);
  } catch (const json::exception& e) {
    throw std::runtime_error(e.what());
  }
  if (!duplicate.empty()) throw std::runtime_error("the key \"" + duplicate + "\" is given twice in one object");
  return j;
}

}  // namespace blocks::agent
