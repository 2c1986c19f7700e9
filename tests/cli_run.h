// Running the `blocks` program (or any shell command) from a test: its exit code and its merged
// stdout and stderr, a background start that returns the pid, and small file helpers.
#pragma once

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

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

// A fresh (removed) path in the temporary folder, of this process alone: two suites at once (a CI
// dry run beside a developer's build) must not remove each other's folders. The same path of a
// process that is gone is removed too, so runs do not pile up.
inline std::filesystem::path FreshTemp(const std::string& prefix, const std::string& name) {
  namespace fs = std::filesystem;
  const fs::path tmp = fs::temp_directory_path();
  const std::string tail = "_" + name;
  std::error_code ec;
  for (fs::directory_iterator it(tmp, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string n = it->path().filename().string();
    if (n.size() <= prefix.size() + tail.size() || n.compare(0, prefix.size(), prefix) != 0 ||
        n.compare(n.size() - tail.size(), tail.size(), tail) != 0)
      continue;
    const std::string pid = n.substr(prefix.size(), n.size() - prefix.size() - tail.size());
    if (pid.empty() || pid.find_first_not_of("0123456789") != std::string::npos || pid.size() > 9) continue;
    if (kill(std::stoi(pid), 0) != 0 && errno == ESRCH) fs::remove_all(it->path(), ec);
  }
  const fs::path p = tmp / (prefix + std::to_string(::getpid()) + tail);
  fs::remove_all(p);
  return p;
}

}  // namespace blocks::testing
