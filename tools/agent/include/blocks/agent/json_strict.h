// JSON as a user's file should be read: a key given twice in one object is an error, not "the
// last one wins".
#pragma once

#include <string>

#include <nlohmann/json.hpp>

namespace blocks::agent {

// Parses `text`; throws std::runtime_error with nlohmann's message for malformed JSON, or naming
// the key that an object gives twice.
nlohmann::json ParseJsonStrict(const std::string& text);

}  // namespace blocks::agent
