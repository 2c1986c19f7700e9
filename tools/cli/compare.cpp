// `blocks compare A.json B.json`: the paired bootstrap difference A - B of two models' errors on
// the same instructions (files of `eval --json`, or of anything writing error_rows.h's rows).
#include <cstdio>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>

#include "blocks/learn/bootstrap.h"
#include "blocks/learn/model_io.h"
#include "cli/commands.h"
#include "experiments/error_rows.h"

namespace blocks::tools {

namespace {

struct CompareOptions {
  std::string a, b;              // files
  std::string model_a, model_b;  // "" = the file's first row
  std::string json_file;
  int draws = 2000;
  uint64_t seed = 1;
};

// The rows compared on one side: the first row, or every row of that model (its seeds).
struct Side {
  std::string model;
  std::vector<std::vector<double>> source, target;  // [seed][instruction]
};

Side Select(const ErrorFile& f, const std::string& model, const char* flag) {
  Side s;
  s.model = model.empty() ? f.rows.front().model : model;
  for (const ErrorFile::Row& r : f.rows) {
    if (r.model != s.model) continue;
    s.source.push_back(r.source);
    s.target.push_back(r.target);
    if (model.empty()) break;  // the first row only
  }
  if (s.source.empty()) {
    std::string have;
    std::set<std::string> seen;
    for (const ErrorFile::Row& r : f.rows)
      if (seen.insert(r.model).second) have += (have.empty() ? "" : ", ") + r.model;
    throw std::invalid_argument(std::string(flag) + " " + model + ": no such row in " + f.file.string() + " (its models: " + have + ")");
  }
  return s;
}

void RunCompare(const CompareOptions& o) {
  if (!o.json_file.empty())
    for (const std::string& input : {o.a, o.b})
      if (std::filesystem::weakly_canonical(o.json_file) == std::filesystem::weakly_canonical(input))
        throw std::invalid_argument("--json " + o.json_file + " is an input; give another file");
  const ErrorFile fa = ReadErrorFile(o.a), fb = ReadErrorFile(o.b);
  CheckSameInstructions(fa, fb);
  const Side a = Select(fa, o.model_a, "--model-a"), b = Select(fb, o.model_b, "--model-b");
  learn::BootstrapOptions bo;
  bo.draws = o.draws;
  bo.seed = o.seed;
  auto seeds = [](const Side& s) { return std::to_string(s.source.size()) + (s.source.size() == 1 ? " row" : " rows, seeds averaged"); };
  std::printf("A = %s (%s, %s)\nB = %s (%s, %s)\n%s split, %d instructions in %zu moves; paired bootstrap over moves, %d draws, seed %llu\n",
              a.model.c_str(), o.a.c_str(), seeds(a).c_str(), b.model.c_str(), o.b.c_str(), seeds(b).c_str(), fa.split.c_str(), fa.n,
              fa.clusters.size(), o.draws, static_cast<unsigned long long>(o.seed));
  std::printf("%-14s %7s %7s   %-22s %7s\n", "", "A", "B", "A - B [95% CI]", "p");
  nlohmann::json out = {{"a", {{"file", o.a}, {"model", a.model}, {"rows", a.source.size()}}},
                        {"b", {{"file", o.b}, {"model", b.model}, {"rows", b.source.size()}}},
                        {"split", fa.split},
                        {"n", fa.n},
                        {"moves", fa.clusters.size()},
                        {"draws", o.draws},
                        {"seed", o.seed},
                        {"level", bo.level}};
  int significant = 0;
  for (const char* q : {"source", "target"}) {
    const bool src = std::string(q) == "source";
    const auto& av = src ? a.source : a.target;
    const auto& bv = src ? b.source : b.target;
    const learn::Difference d = learn::BootstrapDifference(av, bv, fa.clusters, bo);
    const learn::ErrorEstimate ea = learn::BootstrapErrors(av, fa.clusters, bo), eb = learn::BootstrapErrors(bv, fa.clusters, bo);
    for (const char* k : {"median", "mean"}) {
      const bool med = std::string(k) == "median";
      const double diff = med ? d.median : d.mean, p = med ? d.median_p : d.mean_p;
      const learn::Interval ci = med ? d.median_ci : d.mean_ci;
      const bool excludes = learn::ExcludesZero(ci);
      significant += excludes;
      char cell[64];
      std::snprintf(cell, sizeof cell, "%+.2f [%+.2f, %+.2f]", diff, ci.lo, ci.hi);
      std::printf("%-14s %7.2f %7.2f   %-22s %7.4f%s\n", (std::string(q) + " " + k).c_str(), med ? ea.point.median : ea.point.mean,
                  med ? eb.point.median : eb.point.mean, cell, p, excludes ? " *" : "");
      out[q][k] = {{"a", med ? ea.point.median : ea.point.mean},
                   {"b", med ? eb.point.median : eb.point.mean},
                   {"a_ci95", IntervalJson(med ? ea.median_ci : ea.mean_ci)},
                   {"b_ci95", IntervalJson(med ? eb.median_ci : eb.mean_ci)},
                   {"difference", diff},
                   {"ci95", IntervalJson(ci)},
                   {"p", p},
                   {"excludes_zero", excludes}};
    }
  }
  std::printf("* the 95%% interval of A - B excludes 0 (%d of 4); p: two-sided, from the draws' differences\n", significant);
  if (!o.json_file.empty()) learn::WriteFileAtomic(o.json_file, out.dump(2) + "\n");
}

}  // namespace

void RegisterCompare(CLI::App* app) {
  auto* cmd = app->add_subcommand("compare",
                                  "Paired bootstrap difference A - B of two models' errors on the same instructions "
                                  "(two files of eval --json)");
  auto o = std::make_shared<CompareOptions>();
  cmd->add_option("a", o->a, "A: a JSON file of rows (eval --json)")->required()->check(CLI::ExistingFile);
  cmd->add_option("b", o->b, "B: the same instructions' rows of other models")->required()->check(CLI::ExistingFile);
  cmd->add_option("--model-a", o->model_a, "A's rows of this model (several: its seeds, averaged in each draw); default: A's first row");
  cmd->add_option("--model-b", o->model_b, "B's rows of this model; default: B's first row");
  cmd->add_option("--json", o->json_file, "Write the differences as JSON to this file");
  cmd->add_option("--draws", o->draws, "Bootstrap draws (each resamples the moves)")->check(CLI::Range(2000, 1000000));
  cmd->add_option("--seed", o->seed, "Seed of the moves' draws");
  cmd->callback([o] { RunCompare(*o); });
}

}  // namespace blocks::tools
