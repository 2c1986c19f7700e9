// Temporary paths of the tests, one set per process (header only).
#pragma once

#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <string>
#include <system_error>

namespace blocks::testing {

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
