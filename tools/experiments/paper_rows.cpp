#include "experiments/paper_rows.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <limits>

namespace blocks::tools {

const std::optional<PaperRow> FindPaperRow(const std::string& id) {
  static const std::array<PaperRow, 9> kRows = {{
      {"M1", "Bisk et al. (2016), published", 3.29, 3.47, 3.60, 3.70},
      {"M2", "paper's replication of Bisk et al.", 3.13, 3.42, 3.29, 3.50},
      {"M4", "restrictive advice w/o pre-trained model", 3.88, 3.83, 3.56, 3.43},
      {"M5", "4 regions restrictive advice", 2.23, 2.21, 2.18, 2.19},
      {"M6", "corrective advice", 2.76, 2.94, 2.72, 3.06},
      {"M7", "4 regions retry advice", 2.41, 3.02, 2.42, 3.14},
      {"M8", "2 regions self-generated advice", 3.01, 3.31, 3.08, 3.36},
      {"M9", "input-specific self-generated advice", 2.87, 3.12, 2.99, 3.26},
      // The row our no-person model is measured against: the best published model on the blank
      // corpus without advice (Tan & Bansal 2018, best non-ensemble; its source median is not quoted).
      {"auto", "Tan & Bansal (2018), no person", std::numeric_limits<double>::quiet_NaN(), 2.21, 2.78, 3.07,
       "Tan & Bansal 2018 (paper)"},
  }};
  for (const auto& r : kRows)
    if (id == r.id) return r;
  return std::nullopt;
}

std::string FormatPaperRow(const PaperRow& r, int width) {
  char buf[256];
  const std::string label = r.cited != nullptr ? r.cited : std::string(r.id) + " (paper)";
  std::snprintf(buf, sizeof buf, "%-*s", width, label.c_str());
  std::string out = buf;
  const double v[4] = {r.source_median, r.source_mean, r.target_median, r.target_mean};
  for (int i = 0; i < 4; ++i) {
    if (std::isnan(v[i]))
      std::snprintf(buf, sizeof buf, " %8s", "-");
    else
      std::snprintf(buf, sizeof buf, " %8.2f", v[i]);
    out += buf;
    if (i == 1) out += "  ";
  }
  return out;
}

}  // namespace blocks::tools
