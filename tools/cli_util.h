// Small helpers shared by the subcommands.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

namespace blocks::tools {

// "--data" as given (empty = not given) resolved through learn::FindDataDir.
std::filesystem::path ResolveData(const std::string& flag);

std::string FormatDuration(double seconds);  // "1m05s"
// Threads for single-instruction prediction (see learn::LstmEngine): 2 where the machine has them;
// the result does not depend on it.
int InteractiveThreads();

// Creates `dir` (and parents) or throws naming it.
void MakeOutputDirectory(const std::filesystem::path& dir);

// Published numbers of the paper's Table 1, for reference rows.
struct PaperRow {
  const char* id;
  const char* label;
  double source_median, source_mean, target_median, target_mean;
};
const std::optional<PaperRow> FindPaperRow(const std::string& id);

}  // namespace blocks::tools
