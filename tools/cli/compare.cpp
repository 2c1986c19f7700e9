// `blocks compare A.json B.json`: the paired bootstrap difference A - B of two models' errors on
// the same instructions (files of `eval --json`, or of anything writing error_rows.h's rows), and
// with --fail-if-worse the regression gate (gate.h holds both).
#include <cstdio>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "blocks/learn/bootstrap.h"
#include "blocks/learn/model_io.h"
#include "cli/commands.h"
#include "cli/errors.h"
#include "experiments/error_rows.h"
#include "experiments/gate.h"

namespace blocks::tools {

namespace {

struct CompareOptions {
  std::string a, b;              // files or folders
  std::string model_a, model_b;  // "" = the file's first row
  std::string json_file;
  std::vector<std::string> figures;
  bool fail_if_worse = false;
  double margin = kDefaultMarginBlocks, success_margin = kDefaultSuccessMarginPoints;
  bool margin_given = false, success_margin_given = false;
  int draws = 2000;
  uint64_t seed = 1;
};

void RunCompare(const CompareOptions& o) {
  if (!o.json_file.empty())
    for (const std::string& input : {o.a, o.b})
      if (std::filesystem::weakly_canonical(o.json_file) == std::filesystem::weakly_canonical(ResolveRowsFile(input)))
        throw std::invalid_argument("--json " + o.json_file + " is an input; give another file");
  CompareRequest q;
  q.base = o.a;
  q.fresh = o.b;
  q.model_base = o.model_a;
  q.model_fresh = o.model_b;
  q.draws = o.draws;
  q.seed = o.seed;
  q.fail_if_worse = o.fail_if_worse;
  if (o.margin_given) q.margin_blocks = o.margin;
  if (o.success_margin_given) q.success_margin_points = o.success_margin;
  for (const std::string& f : o.figures) q.figures.push_back(ParseFigure(f));
  const CompareResult r = CompareFiles(q);
  std::fputs(r.text.c_str(), stdout);
  if (!o.json_file.empty()) learn::WriteFileAtomic(o.json_file, r.json.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  std::fflush(stdout);
  if (r.failed) throw ExitStatus{kExitCheckFailed};
}

}  // namespace

void RegisterCompare(CLI::App* app) {
  auto* cmd = app->add_subcommand("compare",
                                  "Paired bootstrap difference A - B of two models' errors on the same instructions "
                                  "(two files of eval --json, score.json or simulate's summary.json); with --fail-if-worse, a "
                                  "regression gate for CI: exit 1 when B is worse than A beyond doubt");
  cmd->footer(
      "The gate (--fail-if-worse): A is BASE, B is NEW. A figure is worse when the paired 95% interval of NEW - BASE lies wholly "
      "above the margin (errors, block lengths) or wholly below minus the margin (success, points of percentage); a difference "
      "below 1e-6 block lengths on every instruction is numerical noise and never worse, whatever the margin. One verdict line "
      "per figure, the verdict in --json's \"gate\". Exit 1: worse on a figure; 0: not worse; 2: unusable input.\n"
      "Figures: source-median, source-mean, target-median, target-mean, placement-median, placement-mean (where the block came "
      "to rest vs the gold target), success (the gold block moved and at rest within 1 block length of the gold target). "
      "Default: source-mean,target-mean, and placement-mean,success when both files hold per-instruction physics (score "
      "--physics, simulate); asking for a placement figure of a file without it is an error.\n"
      "In CI: blocks score --split dev --predictions new.jsonl --out new && blocks compare baseline.json new/score.json --fail-if-worse");
  auto o = std::make_shared<CompareOptions>();
  cmd->add_option("a", o->a, "A (BASE): a file of rows (eval --json, score.json, summary.json) or a folder holding score.json or summary.json")
      ->required()->check(CLI::ExistingPath);
  cmd->add_option("b", o->b, "B (NEW): the same instructions' rows of other models")->required()->check(CLI::ExistingPath);
  cmd->add_option("--model-a", o->model_a, "A's rows of this model (several: its seeds, averaged in each draw); default: A's first row");
  cmd->add_option("--model-b", o->model_b, "B's rows of this model; default: B's first row");
  cmd->add_option("--json", o->json_file, "Write the differences (and the gate's verdict) as JSON to this file");
  cmd->add_option("--draws", o->draws, "Bootstrap draws (each resamples the moves)")->check(CLI::Range(2000, 1000000));
  cmd->add_option("--seed", o->seed, "Seed of the moves' draws");
  auto* gate = cmd->add_flag("--fail-if-worse", o->fail_if_worse, "Exit 1 when B is worse than A beyond doubt on a figure (see below)");
  cmd->add_option("--figures", o->figures, "The figures judged, comma-separated (default below)")->delimiter(',')->needs(gate);
  cmd->add_option_function<std::string>("--margin", [o](const std::string& v) {
        o->margin_given = true;
        if (!ParseFinite(v, &o->margin).empty()) throw CLI::ValidationError("--margin", "'" + v + "' is not a finite number of block lengths");
      }, "Block lengths NEW's error may exceed BASE's (default 0.10; 0..10)")->needs(gate);
  cmd->add_option_function<std::string>("--success-margin", [o](const std::string& v) {
        o->success_margin_given = true;
        if (!ParseFinite(v, &o->success_margin).empty())
          throw CLI::ValidationError("--success-margin", "'" + v + "' is not a finite number of points");
      }, "Points of percentage NEW's success rate may fall below BASE's (default 1.0; 0..100)")->needs(gate);
  cmd->callback([o] { RunCompare(*o); });
}

}  // namespace blocks::tools
