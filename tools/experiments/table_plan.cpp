// The command lines of `blocks table --plan` (tools/experiments/table.h).
#include <string>

#include "common/util.h"
#include "experiments/table.h"
#include "experiments/work_plan.h"

namespace blocks::tools {

namespace fs = std::filesystem;

std::vector<std::string> TableCommand(const TableOptions& o) {
  std::vector<std::string> argv = {SelfExecutable().string(), "table", "--out", fs::absolute(o.out).lexically_normal().string(),
                                   "--data", fs::absolute(ResolveData(o.data)).lexically_normal().string(),
                                   "--seeds", std::to_string(o.seeds), "--threads", std::to_string(o.threads)};
  if (!o.board) argv.push_back("--no-board");
  if (!o.rows.empty()) {
    argv.push_back("--rows");
    argv.insert(argv.end(), o.rows.begin(), o.rows.end());
  }
  if (o.epochs > 0) argv.insert(argv.end(), {"--epochs", std::to_string(o.epochs)});
  if (o.grounding_steps > 0) argv.insert(argv.end(), {"--grounding-steps", std::to_string(o.grounding_steps)});
  return argv;
}

}  // namespace blocks::tools
