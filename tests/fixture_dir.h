// A fixture directory built once per test binary: ctest runs every test in its own process, so a
// fixture that takes seconds to build (a trained model) is kept in the temporary directory, keyed
// by the binary's modification time, built into a temporary folder and renamed into place (a
// concurrent builder's copy is as good).
#pragma once

#include <unistd.h>

#include <filesystem>
#include <functional>
#include <string>
#include <system_error>

namespace blocks::testing {

inline std::filesystem::path CachedFixture(const std::string& name, const std::function<void(const std::filesystem::path&)>& build) {
  namespace fs = std::filesystem;
  const auto stamp = fs::last_write_time("/proc/self/exe").time_since_epoch().count();
  const fs::path d = fs::temp_directory_path() / ("blocks_fixture_" + name + "_" + std::to_string(stamp));
  if (fs::exists(d)) return d;
  const fs::path tmp = d.string() + ".tmp." + std::to_string(::getpid());
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  build(tmp);
  std::error_code ec;
  fs::rename(tmp, d, ec);
  if (ec) fs::remove_all(tmp);  // another process got there first
  return d;
}

}  // namespace blocks::testing
