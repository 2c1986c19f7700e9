// Small text helpers the agent layer's readers of typed lines share (private to tools/agent/).
#pragma once

#include <cctype>
#include <string>

namespace blocks::agent {

// `s` without leading and trailing spaces, tabs and line ends.
inline std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t\r\n") - b + 1);
}

// ASCII lower case (commands such as "go" and "retry").
inline std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace blocks::agent
