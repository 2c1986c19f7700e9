#include "cli_util.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <thread>

#include "blocks/learn/data.h"

namespace blocks::tools {

namespace fs = std::filesystem;

fs::path ResolveData(const std::string& flag) {
  return learn::FindDataDir(flag.empty() ? std::nullopt : std::optional<fs::path>(flag));
}

int InteractiveThreads() { return std::thread::hardware_concurrency() >= 2 ? 2 : 1; }

std::string FormatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const long s = std::lround(seconds);
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof buf, "%ldh%02ldm", s / 3600, (s / 60) % 60);
  else if (s >= 60)
    std::snprintf(buf, sizeof buf, "%ldm%02lds", s / 60, s % 60);
  else
    std::snprintf(buf, sizeof buf, "%lds", s);
  return buf;
}

void MakeOutputDirectory(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir)) throw std::runtime_error(dir.string() + ": cannot create output directory");
}

const std::optional<PaperRow> FindPaperRow(const std::string& id) {
  static const std::array<PaperRow, 8> kRows = {{
      {"M1", "Bisk et al. (2016), published", 3.29, 3.47, 3.60, 3.70},
      {"M2", "paper's replication of Bisk et al.", 3.13, 3.42, 3.29, 3.50},
      {"M4", "restrictive advice w/o pre-trained model", 3.88, 3.83, 3.56, 3.43},
      {"M5", "4 regions restrictive advice", 2.23, 2.21, 2.18, 2.19},
      {"M6", "corrective advice", 2.76, 2.94, 2.72, 3.06},
      {"M7", "4 regions retry advice", 2.41, 3.02, 2.42, 3.14},
      {"M8", "2 regions self-generated advice", 3.01, 3.31, 3.08, 3.36},
      {"M9", "input-specific self-generated advice", 2.87, 3.12, 2.99, 3.26},
  }};
  for (const auto& r : kRows)
    if (id == r.id) return r;
  return std::nullopt;
}

}  // namespace blocks::tools
