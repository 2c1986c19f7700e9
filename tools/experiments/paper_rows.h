// The published figures our tables stand beside: the advice paper's Table 1 and the best published
// model without advice.
#pragma once

#include <optional>
#include <string>

namespace blocks::tools {

// Published numbers of the paper's Table 1, for reference rows.
struct PaperRow {
  const char* id;
  const char* label;
  double source_median, source_mean, target_median, target_mean;
  const char* cited = nullptr;  // whose figures, when not the advice paper's (printed instead of "<id> (paper)")
};
const std::optional<PaperRow> FindPaperRow(const std::string& id);  // a NaN figure: not published
// "<id> (paper)" padded to `width`, then the four figures (a dash where one is not published).
std::string FormatPaperRow(const PaperRow& row, int width);

}  // namespace blocks::tools
