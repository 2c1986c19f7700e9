// JSON as a user's file should be read: a key given twice in one object is an error naming its
// line, not "the last one wins" (nlohmann's default). Every reader of a JSON file uses it: the
// corpus, scenes, predictions, run.json / summary.json, episode logs, model metadata.
#pragma once

#include <stdexcept>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace blocks::learn {

// A malformed text or a key given twice. what() is "WHERE:LINE: REASON", or REASON alone when no
// WHERE was given; line() is the line of the text where it was found (counted from the caller's
// `first_line`). REASON is "malformed JSON: " and nlohmann's message (detail()), or names the key.
class JsonError : public std::runtime_error {
 public:
  JsonError(const std::string& where, int line, const std::string& detail, bool malformed);
  int line() const { return line_; }
  const std::string& reason() const { return reason_; }
  const std::string& detail() const { return detail_; }

 private:
  int line_;
  std::string detail_, reason_;
};

// Parses `text`; throws JsonError for malformed JSON ("malformed JSON: " and nlohmann's message)
// or naming the key an object gives twice and the lines of both. `where` (a file name) and
// `first_line` (the line the text starts on, for a line of a JSON Lines file) place it.
nlohmann::json ParseJsonStrict(std::string_view text, const std::string& where = {}, int first_line = 1);

// A whole file, strictly; throws JsonError for bad JSON and std::runtime_error "FILE: cannot read".
nlohmann::json ReadJsonFileStrict(const std::string& file);

}  // namespace blocks::learn
