#include "experiments/cv.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <functional>
#include <optional>
#include <chrono>
#include <cstdio>
#include <set>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "blocks/agent/evaluate.h"
#include "blocks/agent/models.h"
#include "blocks/learn/bootstrap.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "common/files.h"
#include "common/progress.h"
#include "common/util.h"
#include "experiments/error_rows.h"
#include "experiments/recipes.h"
#include "experiments/training_progress.h"
#include "experiments/test_ledger.h"
#include "experiments/step_scheduler.h"
#include "experiments/work_plan.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct CvRow {
  const char* row;     // as --rows names it
  const char* family;  // model directory prefix (as the table's)
  Family recipe;
  const char* reference;  // the row its paired difference is taken against (nullptr: none)
};
constexpr CvRow kRowSpecs[] = {{"M2", "m2", Family::kM2, nullptr},
                               {"M2-board", "board", Family::kM2Board, "M2"},
                               {"auto", "auto", Family::kAuto, "M2-board"}};

const CvRow& CvRowNamed(const std::string& row) {
  for (const CvRow& r : kRowSpecs)
    if (row == r.row) return r;
  throw std::invalid_argument("--rows: '" + row + "' is not a cross-validation row (M2, M2-board, auto)");
}

json TaskNames(const learn::Split& pooled, const std::vector<learn::TaskRef>& refs) {
  json names = json::array();
  for (const learn::TaskRef& r : refs) names.push_back(pooled.tasks[static_cast<size_t>(r.task)].name);
  return names;
}

class Cv {
 public:
  explicit Cv(const CvOptions& o) : o_(o), models_(o.out / "models") {
    for (const std::string& r : o_.rows) rows_.push_back(&CvRowNamed(r));
    if (rows_.empty()) throw std::invalid_argument("--rows: no rows");
  }

  void Run() {
    const auto t0 = std::chrono::steady_clock::now();
    const fs::path data_dir = ResolveData(o_.data);
    const learn::Split train = learn::LoadSplit(data_dir, "train"), dev = learn::LoadSplit(data_dir, "dev"),
                       test = learn::LoadSplit(data_dir, "test");
    // A task in two splits would be pooled twice: held out by one fold while trained on by it.
    learn::CheckSplitsShareNoTask({&train, &dev, &test});
    // One pooled split of every task (train's, dev's, test's in file order): the folds index it.
    std::vector<learn::TaskRef> all;
    const std::vector<const learn::Split*> parts = {&train, &dev, &test};
    for (int p = 0; p < 3; ++p)
      for (int t = 0; t < static_cast<int>(parts[static_cast<size_t>(p)]->tasks.size()); ++t) all.push_back({p, t});
    pooled_ = learn::SplitOfTasks(parts, all, "pooled");
    for (const learn::Task& t : test.tasks) test_tasks_.insert(t.name);
    folds_ = learn::DealFolds(static_cast<int>(pooled_.tasks.size()), o_.folds);
    fs::create_directories(models_);
    std::printf("cross-validation: %zu tasks, %zu instructions, %d folds by task, rows", pooled_.tasks.size(),
                pooled_.examples.size(), o_.folds);
    for (const CvRow* r : rows_) std::printf(" %s", r->row);
    std::printf(", %d seed%s -> %s\n", o_.seeds, o_.seeds == 1 ? "" : "s", o_.out.c_str());
    std::fflush(stdout);

    // Every step (fold, row, seed) first counted with its cost, then run.
    TrainingProgress progress{stdout};
    struct Job {
      int fold, seed;
      const CvRow* row;
      size_t index;
      StepOwner owner;  // kElsewhere: under --step, another step's (not run here)
    };
    std::vector<Job> jobs;
    std::vector<FoldData> data(folds_.size());
    for (size_t k = 0; k < folds_.size(); ++k) {
      data[k] = MakeFold(k);
      for (const CvRow* r : rows_)
        for (int s = 1; s <= o_.seeds; ++s) {
          const PairRecipe recipe = Recipe(*r, s);
          const fs::path dir = Dir(k, *r, s);
          const double cost = recipe.config.epochs * PairEpochCoreSeconds(r->family) *
                              static_cast<double>(data[k].splits.train.examples.size()) / 2493.0;  // the cost's train size
          const bool done = Finished(recipe, data[k].splits, dir);
          const std::string name = dir.filename().string();
          const StepOwner owner = o_.step.empty() || name == o_.step ? StepOwner::kThisRun : StepOwner::kElsewhere;
          jobs.push_back({static_cast<int>(k), s, r, progress.Plan(name, cost, done, owner), owner});
          jobs_plan_.steps.push_back({name, {}, cost, done, Command({"--step", name})});
        }
    }
    jobs_plan_.assemble = Command({"--no-train"});
    if (o_.plan) {
      WritePlanAndSay(jobs_plan_, o_.out / "plan");
      return;
    }
    if (!o_.step.empty()) {
      FindStep(jobs_plan_, o_.step, "cross-validation");
      CheckStepAgainstPlanFolder(jobs_plan_, o_.step, o_.out / "plan");
    }
    const auto run_start = std::chrono::steady_clock::now();
    // Each step's job, run once a core is free (tools/experiments/step_scheduler.h); under --step only that one.
    std::vector<std::function<void(learn::CoreShare*)>> step_jobs(jobs.size());
    for (const Job& j : jobs) {
      const fs::path dir = Dir(static_cast<size_t>(j.fold), *j.row, j.seed);
      if (j.owner == StepOwner::kElsewhere) continue;  // another process's step
      step_jobs[j.index] = [&, j, dir](learn::CoreShare* cores) {
        const std::string what = dir.filename().string();
        PairRecipe recipe = Recipe(*j.row, j.seed);
        const bool cached = Finished(recipe, data[static_cast<size_t>(j.fold)].splits, dir);
        if (!cached && !o_.train)
          throw std::runtime_error(what + " is not trained yet in " + models_.string() + " (run without --no-train)");
        progress.StepStarts(j.index, what, cached, Since(run_start));
        if (cached) return;
        recipe.config.cores = cores;
        TrainPair(recipe, data[static_cast<size_t>(j.fold)].splits, dir, &progress, j.index);
        progress.Finish(j.index);
      };
    }
    std::atomic<bool> cancel{false};
    progress.StopWhen(&cancel);
    RunPlanSteps(jobs_plan_, step_jobs, o_.threads, &cancel);
    progress.End();
    const double trained = Since(t0);
    if (!o_.step.empty()) {
      std::printf("step %s done (%s)\n", o_.step.c_str(), FormatDuration(trained).c_str());
      return;
    }
    const json report = Assemble(data);
    learn::WriteFileAtomic(o_.out / "cv.json", report.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
    const std::string md = Markdown(report);
    learn::WriteFileAtomic(o_.out / "cv.md", md);
    std::printf("\n%s\nwrote %s/cv.json, cv.md (%s training, %s in all)\n", md.c_str(), o_.out.c_str(), FormatDuration(trained).c_str(),
                FormatDuration(Since(t0)).c_str());
  }

 private:
  struct FoldData {
    Splits splits;
    learn::Split held_out;
  };

  static double Since(std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  }
  // Flat in DIR/models/, so one test ledger there holds every fold's reads (test_ledger.h).
  std::string FoldName(size_t k) const { return "folds" + std::to_string(o_.folds) + "-fold" + std::to_string(k + 1); }
  fs::path Dir(size_t k, const CvRow& r, int seed) const {
    return models_ / (FoldName(k) + "-" + r.family + "-seed" + std::to_string(seed));
  }
  PairRecipe Recipe(const CvRow& r, int seed) const {
    return tools::Recipe(r.recipe, Scale::kPaper, {seed, o_.threads, o_.epochs, {}, {}});
  }

  // This run's command line (absolute paths) with `tail`: what a plan's steps and its assembling run.
  std::vector<std::string> Command(const std::vector<std::string>& tail) const {
    std::vector<std::string> argv = {SelfExecutable().string(), "cv", "--out", fs::absolute(o_.out).lexically_normal().string(),
                                     "--data", fs::absolute(ResolveData(o_.data)).lexically_normal().string(),
                                     "--folds", std::to_string(o_.folds), "--seeds", std::to_string(o_.seeds),
                                     "--threads", std::to_string(o_.threads), "--rows"};
    for (const CvRow* r : rows_) argv.push_back(r->row);
    if (o_.epochs > 0) argv.insert(argv.end(), {"--epochs", std::to_string(o_.epochs)});
    if (o_.ensemble) argv.push_back("--ensemble");
    argv.insert(argv.end(), tail.begin(), tail.end());
    return argv;
  }

  // A finished run of this recipe (the table's rule: with its checkpoints, every epoch done).
  static bool Finished(const PairRecipe& recipe, const Splits& data, const fs::path& dir) {
    if (!learn::ModelDir(dir).Trained()) return false;
    LoadTrainedPair(recipe, dir);  // every file the assembling reads, or an error naming it
    return FinishedPair(recipe, data, dir);
  }

  // The fold's splits, and its record (foldsF-foldK.json): a folder dealt otherwise is refused.
  FoldData MakeFold(size_t k) const {
    const learn::Fold& f = folds_[k];
    const std::vector<const learn::Split*> parts = {&pooled_};
    FoldData d;
    d.splits.train = learn::SplitOfTasks(parts, f.train, "fold" + std::to_string(k + 1) + "-train");
    d.splits.dev = learn::SplitOfTasks(parts, f.dev, "fold" + std::to_string(k + 1) + "-dev");
    d.held_out = learn::SplitOfTasks(parts, f.held_out, "fold" + std::to_string(k + 1) + "-held-out");
    const json record = {{"fold", k + 1},
                         {"folds", o_.folds},
                         {"held_out", TaskNames(pooled_, f.held_out)},
                         {"dev", TaskNames(pooled_, f.dev)},
                         {"train", TaskNames(pooled_, f.train)},
                         {"instructions", {{"held_out", d.held_out.examples.size()},
                                           {"dev", d.splits.dev.examples.size()},
                                           {"train", d.splits.train.examples.size()}}},
                         {"data_crc32", {{"held_out", d.held_out.checksum}, {"dev", d.splits.dev.checksum},
                                         {"train", d.splits.train.checksum}}}};
    const fs::path file = models_ / (FoldName(k) + ".json");
    if (fs::exists(file)) {
      const json have = ReadJsonFile(file, "a fold record");
      if (have != record)
        throw std::runtime_error(file.string() + ": this fold was dealt from other data or another rule than this run's (" +
                                 std::to_string(d.held_out.examples.size()) + " held-out instructions, CRC-32 " +
                                 std::to_string(d.held_out.checksum) + "); use another --out");
    } else {
      learn::WriteFileAtomic(file, record.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
    }
    return d;
  }

  // Out-of-fold errors: each row's seeds on every fold's held-out tasks, pooled in fold order.
  json Assemble(const std::vector<FoldData>& data) {
    std::vector<learn::TaskRef> order;
    for (const learn::Fold& f : folds_) order.insert(order.end(), f.held_out.begin(), f.held_out.end());
    const learn::Split out_of_fold = learn::SplitOfTasks({&pooled_}, order, "out-of-fold");
    const learn::Clusters clusters = learn::MoveClusters(out_of_fold);
    json per_fold = json::array();
    std::vector<LedgerModel> read;
    struct Job {
      size_t row, fold;
      int seed;
    };
    std::vector<Job> jobs;
    for (size_t r = 0; r < rows_.size(); ++r)
      for (size_t k = 0; k < folds_.size(); ++k)
        for (int s = 1; s <= o_.seeds; ++s) jobs.push_back({r, k, s});
    struct Result {
      std::vector<double> errors[2];
      LedgerModel model;
    };
    std::vector<Result> results(jobs.size());
    // With --ensemble, each row's seeds of a fold also run as one ensemble (seed 0 here).
    const bool ensembles = o_.ensemble && o_.seeds >= 2;
    if (ensembles)
      for (size_t r = 0; r < rows_.size(); ++r)
        if (rows_[r]->recipe == Family::kAuto)
          for (size_t k = 0; k < folds_.size(); ++k) jobs.push_back({r, k, 0});
    results.resize(jobs.size());
    RunParallel(jobs.size(), o_.threads, [&](size_t j) {
      const Job& job = jobs[j];
      std::optional<agent::ModelSet> models;
      fs::path dir;
      if (job.seed > 0) {
        dir = Dir(job.fold, *rows_[job.row], job.seed);
        models.emplace(agent::ModelSet::Load(dir));
      } else {
        std::vector<fs::path> members;
        for (int s = 1; s <= o_.seeds; ++s) members.push_back(Dir(job.fold, *rows_[job.row], s));
        dir = models_ / (FoldName(job.fold) + "-" + rows_[job.row]->family + "-ensemble" + std::to_string(o_.seeds));
        models.emplace(agent::ModelSet::LoadEnsemble(dir, members, learn::EnsembleReadout::kMedian, ""));
      }
      agent::FollowSettings follow;
      follow.enabled = false;
      for (const auto q : learn::kQuantities)
        results[j].errors[static_cast<int>(q)] =
            agent::EvaluateCoordinate(models->Coordinate(q), data[job.fold].held_out, nullptr, follow).errors;
      results[j].model = {dir, models->Fingerprint()};
    });
    // The report's rows: each row, then its ensemble; errors[q][seed] per instruction of out_of_fold.
    struct ReportRow {
      std::string name, reference;
      int seeds = 1;
      bool ensemble = false;
      std::array<std::vector<std::vector<double>>, 2> errors;
      std::vector<std::string> fingerprints;
    };
    std::vector<ReportRow> report;
    std::vector<size_t> single_of(rows_.size()), ensemble_of(rows_.size(), SIZE_MAX);
    for (size_t r = 0; r < rows_.size(); ++r) {
      single_of[r] = report.size();
      report.push_back({rows_[r]->row, rows_[r]->reference ? rows_[r]->reference : "", o_.seeds, false, {}, {}});
      if (ensembles && rows_[r]->recipe == Family::kAuto) {
        ensemble_of[r] = report.size();
        report.push_back({std::string(rows_[r]->row) + " x" + std::to_string(o_.seeds), rows_[r]->row, 1, true, {}, {}});
      }
    }
    for (ReportRow& row : report)
      for (auto& side : row.errors) side.assign(static_cast<size_t>(row.seeds), {});
    for (size_t j = 0; j < jobs.size(); ++j) {
      const Job& job = jobs[j];
      ReportRow& row = report[job.seed > 0 ? single_of[job.row] : ensemble_of[job.row]];
      for (int q = 0; q < 2; ++q) {
        auto& pooled = row.errors[static_cast<size_t>(q)][static_cast<size_t>(std::max(job.seed, 1) - 1)];
        pooled.insert(pooled.end(), results[j].errors[q].begin(), results[j].errors[q].end());
      }
      row.fingerprints.push_back(results[j].model.fingerprint);
      read.push_back(results[j].model);
    }
    json rows = json::array();
    json ledger_rows = json::array();
    const fs::path ledger = models_ / kTestLedgerName;
    std::string shown;  // the rows' figures (after the ledger's line)
    for (const ReportRow& rr : report) {
      json ours;
      learn::ErrorSummary summary[2];
      for (const auto q : learn::kQuantities) {
        const int i = static_cast<int>(q);
        const learn::ErrorEstimate e = learn::BootstrapErrors(rr.errors[static_cast<size_t>(i)], clusters);
        summary[i] = e.point;
        json seeds = json::array();
        for (const auto& s : rr.errors[static_cast<size_t>(i)]) {
          const learn::ErrorSummary one = learn::Summarize(s);
          seeds.push_back({{"median", one.median}, {"mean", one.mean}});
        }
        ours[learn::QuantityName(q)] = {{"median", e.point.median}, {"mean", e.point.mean}, {"median_ci95", IntervalJson(e.median_ci)},
                                        {"mean_ci95", IntervalJson(e.mean_ci)}, {"per_seed", seeds}};
      }
      // Per fold (seeds averaged): how much the folds differ.
      json folds = json::array();
      size_t at = 0;
      for (size_t k = 0; k < folds_.size(); ++k) {
        const size_t n = data[k].held_out.examples.size();
        json f = {{"fold", k + 1}, {"instructions", n}};
        for (const auto q : learn::kQuantities) {
          double median = 0, mean = 0;
          for (const auto& s : rr.errors[static_cast<size_t>(q)]) {
            const learn::ErrorSummary one = learn::Summarize(std::vector<double>(s.begin() + static_cast<long>(at),
                                                                                 s.begin() + static_cast<long>(at + n)));
            median += one.median / rr.seeds;
            mean += one.mean / rr.seeds;
          }
          f[learn::QuantityName(q)] = {{"median", median}, {"mean", mean}};
        }
        folds.push_back(f);
        at += n;
      }
      json row = {{"row", rr.name}, {"ours", ours}, {"folds", folds}, {"seeds", rr.seeds}};
      if (rr.ensemble) row["ensemble_of_seeds"] = o_.seeds;  // one model: the row's seeds of each fold, pooled
      if (!rr.reference.empty())
        for (const ReportRow& b : report)
          if (b.name == rr.reference) {
            json d = {{"against", b.name}};
            for (const auto q : learn::kQuantities) {
              const int i = static_cast<int>(q);
              d[learn::QuantityName(q)] = DifferenceJson(
                  learn::BootstrapDifference(rr.errors[static_cast<size_t>(i)], b.errors[static_cast<size_t>(i)], clusters));
            }
            row["difference"] = d;
          }
      const int reads = CountTestReads(ledger, rr.fingerprints);
      shown += StrPrintf("%-9s source %.2f / %.2f  target %.2f / %.2f  (out of fold; its folds' test tasks read %d time%s before)\n",
                         rr.name.c_str(), summary[0].median, summary[0].mean, summary[1].median, summary[1].mean, reads,
                         reads == 1 ? "" : "s");
      rows.push_back(row);
      ledger_rows.push_back(LedgerRow("cv " + rr.name, summary[0], summary[1]));
    }
    // The held-out folds hold the test split's tasks: this run read test. Its figures are shown once
    // the ledger has the line, so a run killed before has shown nothing the ledger lacks.
    AppendTestLedger(read, ledger_rows);
    std::fputs(shown.c_str(), stdout);
    std::fflush(stdout);
    json folds = json::array();
    for (size_t k = 0; k < folds_.size(); ++k)
      folds.push_back({{"fold", k + 1}, {"held_out", TaskNames(pooled_, folds_[k].held_out)}, {"dev", TaskNames(pooled_, folds_[k].dev)},
                       {"instructions", data[k].held_out.examples.size()}});
    size_t test_instructions = 0;
    for (const learn::Example& ex : out_of_fold.examples) test_instructions += test_tasks_.count(ex.task);
    return {{"split", "cross-validation"},
            {"n", out_of_fold.examples.size()},
            {"moves", clusters.size()},
            {"tasks", out_of_fold.tasks.size()},
            {"test_instructions", test_instructions},
            {"data_crc32", out_of_fold.checksum},
            {"folds", folds},
            {"rows", rows}};
  }

  static std::string Markdown(const json& report) {
    std::ostringstream md;
    char buf[256];
    md << "## Task-level cross-validation (" << report["folds"].size() << " folds by task; out-of-fold errors over " << report["n"]
       << " instructions, " << report["moves"] << " moves, " << report["tasks"]
       << " tasks; block lengths; seeds averaged [95% interval, moves resampled])\n\n"
       << "| row | source median | source mean | target median | target mean |\n| --- | --- | --- | --- | --- |\n";
    for (const json& r : report["rows"]) {
      md << "| " << r["row"].get<std::string>() << " |";
      for (const char* q : {"source", "target"})
        for (const char* k : {"median", "mean"}) {
          const json& ci = r["ours"][q][std::string(k) + "_ci95"];
          std::snprintf(buf, sizeof buf, " %.2f [%.2f, %.2f] |", r["ours"][q][k].get<double>(), ci[0].get<double>(), ci[1].get<double>());
          md << buf;
        }
      md << "\n";
    }
    md << "\n### Paired differences (row minus reference, the same draws of moves; * the interval excludes 0)\n\n"
       << "| row | against | source median | source mean | target median | target mean |\n| --- | --- | --- | --- | --- | --- |\n";
    for (const json& r : report["rows"]) {
      if (!r.contains("difference")) continue;
      md << "| " << r["row"].get<std::string>() << " | " << r["difference"]["against"].get<std::string>() << " |"
         << DifferenceCells(r["difference"]) << "\n";
    }
    md << "\n### Per fold (seeds averaged; median / mean)\n\n| row | fold | instructions | source | target |\n| --- | --- | --- | --- | --- |\n";
    for (const json& r : report["rows"])
      for (const json& f : r["folds"]) {
        std::snprintf(buf, sizeof buf, "| %s | %d | %d | %.2f / %.2f | %.2f / %.2f |\n", r["row"].get<std::string>().c_str(),
                      f["fold"].get<int>(), f["instructions"].get<int>(), f["source"]["median"].get<double>(),
                      f["source"]["mean"].get<double>(), f["target"]["median"].get<double>(), f["target"]["mean"].get<double>());
        md << buf;
      }
    return md.str();
  }

  CvOptions o_;
  fs::path models_;
  std::vector<const CvRow*> rows_;
  learn::Split pooled_;
  std::set<std::string> test_tasks_;
  std::vector<learn::Fold> folds_;
  WorkPlan jobs_plan_{"cv", {}, {}};  // every (fold, row, seed) pair, as planned
};

}  // namespace

void RunCv(const CvOptions& options) {
  if (options.seeds < 1) throw std::invalid_argument("--seeds must be at least 1");
  if (options.ensemble && options.seeds < 2)
    throw std::invalid_argument("--ensemble pools a row's seeds: give --seeds 2 or more (" + std::to_string(options.seeds) + " given)");
  if (options.ensemble && std::find(options.rows.begin(), options.rows.end(), "auto") == options.rows.end())
    throw std::invalid_argument("--ensemble pools the auto row's seeds: --rows has no auto");
  CheckPlanFlags(options.plan, options.step, options.train);
  // Two runs on one folder would train the same models twice; the steps of one plan run at once on
  // one folder, each locking its own pair's folder (TrainPair).
  std::optional<DirectoryLock> lock;
  if (options.step.empty()) lock.emplace(options.out);
  Cv(options).Run();
}

}  // namespace blocks::tools
