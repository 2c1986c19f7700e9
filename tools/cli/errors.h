// The program's error tiers: a user's mistake (a bad option, file or value) exits 2 with the
// message, which names what was wrong; a broken internal check exits 3 with "internal error" and
// what to report. Separate from main so that the tests hold the rule.
#pragma once

#include <cstdio>
#include <exception>

#include "blocks/learn/tensor.h"

namespace blocks::tools {

inline constexpr int kExitCheckFailed = 1;  // a command that ran to its answer, and the answer is "no" (a gate)
inline constexpr int kExitUserError = 2;
inline constexpr int kExitInternalError = 3;

// Thrown by a command that ran and must exit with `code` (compare --fail-if-worse: 1); main returns it.
struct ExitStatus {
  int code;
};

// Prints the exception for a person and returns the exit code of its tier.
inline int ReportError(const std::exception& e, std::FILE* err) {
  if (dynamic_cast<const learn::InternalError*>(&e) != nullptr) {
    std::fprintf(err,
                 "blocks: internal error: %s\n"
                 "This is a bug in advice-blocks, not in what you typed. Please report it with the command line, "
                 "this message and `blocks --version`.\n",
                 e.what());
    return kExitInternalError;
  }
  std::fprintf(err, "blocks: error: %s\n", e.what());
  return kExitUserError;
}

}  // namespace blocks::tools
