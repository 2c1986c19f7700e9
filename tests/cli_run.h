// Running the `blocks` program (or any shell command) from a test: its exit code and its merged
// stdout and stderr, a background start that returns the pid, and small file helpers.
#pragma once

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "temp_dir.h"

namespace blocks::testing {

struct CliRun {
  int code;  // exit code; -1 when the command could not run or was killed by a signal
  std::string output;
};

inline CliRun RunShell(const std::string& command) {
  FILE* p = popen((command + " 2>&1").c_str(), "r");
  CliRun r{-1, ""};
  if (p == nullptr) return r;
  std::array<char, 4096> buf{};
  while (fgets(buf.data(), buf.size(), p) != nullptr) r.output += buf.data();
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

#ifdef BLOCKS_BINARY
inline CliRun Blocks(const std::string& args) { return RunShell(std::string(BLOCKS_BINARY) + " " + args); }

// Starts `blocks ARGS` in the background (output discarded); returns its pid, 0 on failure.
inline int Spawn(const std::string& args) {
  const std::string cmd = std::string(BLOCKS_BINARY) + " " + args + " > /dev/null 2>&1 & echo $!";
  FILE* p = popen(cmd.c_str(), "r");
  int pid = 0;
  if (p == nullptr || fscanf(p, "%d", &pid) != 1) pid = 0;
  if (p != nullptr) pclose(p);
  return pid;
}
#endif

// Generous limits: a sanitizer build on a loaded machine runs 10-50 times slower, and these
// waits return as soon as the condition holds.
inline constexpr int kWaitSeconds = 600;

// Waits (up to kWaitSeconds) for a process to be gone.
inline void WaitGone(int pid) {
  for (int i = 0; i < kWaitSeconds * 50 && kill(pid, 0) == 0; ++i) usleep(20000);
}

inline size_t CountLines(const std::filesystem::path& f) {
  std::ifstream in(f);
  size_t n = 0;
  std::string line;
  while (std::getline(in, line)) ++n;
  return n;
}

// Waits (up to kWaitSeconds) until `f` has at least `lines` lines, or the process `pid` is gone.
inline void WaitForLines(const std::filesystem::path& f, size_t lines, int pid) {
  for (int i = 0; i < kWaitSeconds * 100 && CountLines(f) < lines && kill(pid, 0) == 0; ++i) usleep(10000);
}

}  // namespace blocks::testing
