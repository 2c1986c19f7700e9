#include "blocks/learn/json_strict.h"

#include <algorithm>
#include <fstream>
#include <iterator>
#include <map>
#include <sstream>
#include <vector>

namespace blocks::learn {

using nlohmann::json;

namespace {
std::string Reason(const std::string& detail, bool malformed) { return malformed ? "malformed JSON: " + detail : detail; }
}  // namespace

JsonError::JsonError(const std::string& where, int line, const std::string& detail, bool malformed)
    : std::runtime_error(where.empty() ? Reason(detail, malformed) : where + ":" + std::to_string(line) + ": " + Reason(detail, malformed)),
      line_(line), detail_(detail), reason_(Reason(detail, malformed)) {}

namespace {

// A pointer into the text that tells how far the parser has read: nlohmann's callback gives a key
// but not its place, and its lexer reads one character at a time, so when a key is reported the
// reader stands just past its closing quote.
struct TrackedChar {
  using iterator_category = std::input_iterator_tag;
  using value_type = char;
  using difference_type = std::ptrdiff_t;
  using pointer = const char*;
  using reference = const char&;
  const char* p;
  const char** reached;
  reference operator*() const { return *p; }
  TrackedChar& operator++() {
    *reached = ++p;
    return *this;
  }
  TrackedChar operator++(int) {
    TrackedChar old = *this;
    ++*this;
    return old;
  }
  bool operator==(const TrackedChar& o) const { return p == o.p; }
  bool operator!=(const TrackedChar& o) const { return p != o.p; }
};

int LineAt(std::string_view text, size_t offset, int first_line) {
  offset = std::min(offset, text.size());
  return first_line + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(offset), '\n'));
}

}  // namespace

json ParseJsonStrict(std::string_view text, const std::string& where, int first_line) {
  const char* reached = text.data();
  std::vector<std::map<std::string, size_t>> keys;  // per open object: its keys and where each ended
  std::string duplicate;
  size_t first_at = 0, again_at = 0;
  const json::parser_callback_t check = [&](int, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start: keys.emplace_back(); break;
      case json::parse_event_t::object_end: keys.pop_back(); break;
      case json::parse_event_t::key: {
        const size_t at = static_cast<size_t>(reached - text.data());
        const auto [it, fresh] = keys.back().emplace(parsed.get<std::string>(), at);
        if (!fresh && duplicate.empty()) {
          duplicate = it->first;
          first_at = it->second;
          again_at = at;
        }
        break;
      }
      default: break;
    }
    return true;
  };
  json j;
  try {
    j = json::parse(TrackedChar{text.data(), &reached}, TrackedChar{text.data() + text.size(), &reached}, check);
  } catch (const json::parse_error& e) {
    // e.byte: the 1-based position of the character the parser stopped at.
    throw JsonError(where, LineAt(text, e.byte > 0 ? e.byte - 1 : 0, first_line), e.what(), true);
  } catch (const json::exception& e) {  // a number too large to store
    throw JsonError(where, LineAt(text, static_cast<size_t>(reached - text.data()), first_line), e.what(), true);
  }
  if (!duplicate.empty()) {
    const int first = LineAt(text, first_at, first_line), again = LineAt(text, again_at, first_line);
    throw JsonError(where, again,
                    "the key \"" + duplicate + "\" is given twice in one object" +
                        (first == again ? std::string() : " (first at line " + std::to_string(first) + ")"),
                    false);
  }
  return j;
}

json ReadJsonFileStrict(const std::string& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(file + ": cannot read");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ParseJsonStrict(ss.str(), file);
}

}  // namespace blocks::learn
