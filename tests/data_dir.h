// The corpus for tests, found the way the program finds it (learn::FindDataDir): $BLOCKS_DATA,
// then the checkout's ./data, then ../shared/data/bisk2016 beside the checkout. A test that needs
// the corpus and finds none fails with the places tried (it never skips: CI has ../shared).
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <string>

namespace blocks::testing {

inline std::filesystem::path DataDir() {
  namespace fs = std::filesystem;
  std::string tried;
  auto has = [&](const fs::path& d) {
    tried += " " + d.string();
    return fs::exists(d / "trainset_blank.json.gz");
  };
  if (const char* env = std::getenv("BLOCKS_DATA"); env != nullptr && *env != '\0' && has(env)) return env;
  const fs::path source(BLOCKS_SOURCE_DIR);
  if (has(source / "data")) return source / "data";
  if (has(source / ".." / "shared" / "data" / "bisk2016")) return source / ".." / "shared" / "data" / "bisk2016";
  const std::string msg = "blocks-world data not found; tried" + tried + " (set BLOCKS_DATA or run tools/scripts/fetch_data.sh data)";
  ADD_FAILURE() << msg;
  throw std::runtime_error(msg);
}

}  // namespace blocks::testing
