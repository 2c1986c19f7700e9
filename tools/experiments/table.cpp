#include "experiments/table.h"

#include <algorithm>
#include <array>
#include <optional>
#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>
#include <tuple>
#include <cmath>
#include <cstdio>
#include <exception>
#include <utility>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "blocks/agent/evaluate.h"
#include "blocks/agent/models.h"
#include "blocks/agent/protocol.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/bootstrap.h"
#include "common/files.h"
#include "common/progress.h"
#include "common/util.h"
#include "experiments/error_rows.h"
#include "experiments/recipes.h"
#include "experiments/table_assembly.h"
#include "experiments/run_progress.h"
#include "experiments/step_scheduler.h"
#include "experiments/test_ledger.h"
#include "experiments/seed_stats.h"
#include "experiments/work_plan.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using learn::Quantity;
using nlohmann::json;

namespace {

class Table {
 public:
  explicit Table(const TableOptions& o) : o_(o), models_(o.out / "models") {}

  void Run() {
    const auto t0 = std::chrono::steady_clock::now();
    const auto data_dir = ResolveData(o_.data);
    // The work as a value, computed once: its steps, planned as their files say (with their costs,
    // for the whole run's ETA), then run by the scheduler.
    BuildSteps();
    for (const TableStep& step : steps_) {
      const bool cached = step.files_done();
      progress_.Plan(step.what, step.cost, cached, OtherStep(step.id) ? StepOwner::kElsewhere : StepOwner::kThisRun);
      plan_.steps.push_back({step.id, step.depends, step.cost, cached, PlanCommand({"--step", step.id})});
    }
    plan_.assemble = PlanCommand({"--no-train"});
    if (o_.plan) {
      WritePlan();
      return;
    }
    if (!o_.step.empty()) {
      CheckStep();
      CheckStepAgainstPlanFolder(plan_, o_.step, o_.out / "plan");
    }
    data_.train = learn::LoadSplit(data_dir, "train");
    data_.dev = learn::LoadSplit(data_dir, "dev");
    if (o_.step.empty()) test_ = learn::LoadSplit(data_dir, "test");
    learn::CheckSplitsShareNoTask(o_.step.empty() ? std::vector<const learn::Split*>{&data_.train, &data_.dev, &test_}
                                                  : std::vector<const learn::Split*>{&data_.train, &data_.dev});
    run_start_ = std::chrono::steady_clock::now();
    // Each step's job, run once the steps it reads are done; another process's steps (--step) have none.
    std::vector<std::function<void(learn::CoreShare*)>> jobs(steps_.size());
    for (size_t index = 0; index < steps_.size(); ++index)
      if (!OtherStep(steps_[index].id)) jobs[index] = [this, index](learn::CoreShare* cores) { RunStep(index, cores); };
    progress_.StopWhen(&cancel_);
    RunPlanSteps(plan_, jobs, o_.threads, &cancel_);
    progress_.End();
    const double trained = Since(t0);
    if (!o_.step.empty()) {
      std::printf("step %s done (%s)\n", o_.step.c_str(), FormatDuration(trained).c_str());
      return;
    }
    AssembleTables(o_, models_, test_, trained, t0);
  }

 private:
  static double Since(std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  }
  fs::path Dir(const std::string& family, int seed) const { return models_ / (family + "-seed" + std::to_string(seed)); }
  fs::path GroundingFile(learn::GroundingKind k) const { return models_ / "grounding" / (std::string(learn::GroundingKindName(k)) + ".blkm"); }
  fs::path SquaresFile() const { return models_ / "squares" / "restrictive.blkm"; }

  // --step NAME: whether step `id` is another one, another process's work: planned as such (outside
  // this run's share and ETA), and skipped when the steps run (counted, not checked: another
  // process may be training it).
  bool OtherStep(const std::string& id) const { return !o_.step.empty() && id != o_.step; }

  std::vector<std::string> PlanCommand(const std::vector<std::string>& tail) {
    if (table_command_.empty()) table_command_ = TableCommand(o_);
    std::vector<std::string> argv = table_command_;
    argv.insert(argv.end(), tail.begin(), tail.end());
    return argv;
  }

  // --step NAME: a step of this plan whose dependencies are done.
  void CheckStep() const {
    std::map<std::string, bool> done;
    for (const PlanStep& p : plan_.steps) done[p.name] = p.done;
    for (const std::string& d : FindStep(plan_, o_.step, "table").depends)
      if (!done.at(d))
        throw std::runtime_error("--step " + o_.step + " reads " + d + ", which is not trained yet in " + models_.string() +
                                 " (run --step " + d + " first)");
  }

  // --plan: the steps as DIR/plan/ (tools/experiments/work_plan.h), nothing trained.
  void WritePlan() {
    WritePlanAndSay(plan_, o_.out / "plan");
  }

  // A step of the table's work, as a value: what it trains, the steps it reads (`depends`, by
  // their ids in the plan: --plan, --step), its cost (core-seconds), whether it is done as its
  // files say (the plan, before anything runs) and once its files are loaded and checked (when its
  // turn comes: a cache of another recipe is refused there), and how it trains (with its index in
  // `progress_`, to report its share done and its end, and its share of the cores).
  using TrainFn = std::function<void(size_t, learn::CoreShare*)>;
  struct TableStep {
    std::string what, id;
    std::vector<std::string> depends;
    double cost = 0;
    std::function<bool()> files_done, checked_done;
    TrainFn train;
  };
  void Step(const std::string& what, const std::string& id, std::vector<std::string> depends, double cost,
            std::function<bool()> files_done, std::function<bool()> checked_done, TrainFn train) {
    steps_.push_back({what, id, std::move(depends), cost, std::move(files_done), std::move(checked_done), std::move(train)});
  }
  // Step `index`'s job: skipped when its output is there (checked), else trained unless --no-train.
  void RunStep(size_t index, learn::CoreShare* cores) {
    const TableStep& step = steps_[index];
    const bool cached = step.checked_done();
    if (!cached && !o_.train)
      throw std::runtime_error(step.what + " is not trained yet in " + models_.string() + " (run without --no-train)");
    progress_.StepStarts(index, step.what, cached, Since(run_start_));
    if (!cached) step.train(index, cores);
  }

  // `epochs`: the family's own (0: the trainer's default); --epochs overrides every family's.
  // A family's table recipe for seed `seed` (--epochs, where given, instead of the recipe's).
  PairRecipe PaperRecipe(Family family, int seed, fs::path grounding = {}, fs::path init_dir = {}) const {
    return Recipe(family, Scale::kPaper, {seed, o_.threads, o_.epochs, std::move(grounding), std::move(init_dir)});
  }

  bool Needs(const std::string& family) const { return TableNeeds(o_, family); }

  // A cached grounding model must be this recipe's: a model of an earlier recipe (the squares'
  // balanced drawing) is not silently reused, nor are the pairs trained on it (Pair, which reads
  // the fingerprint recorded here).
  void CheckGroundingRecipe(const fs::path& file, learn::GroundingKind kind, const learn::GroundingTrainConfig& c) {
    const learn::GroundingModel m = learn::LoadGroundingModel(file);
    // What a model file records of its recipe, in the recipe's own terms (its steps as recorded:
    // the file's count is 64-bit).
    learn::GroundingTrainConfig recorded;
    recorded.coordinate_scale = m.config.coordinate_scale;
    recorded.centred_squares = m.config.centred_squares;
    recorded.square_sampling = m.square_sampling;
    recorded.square_word_dropout = m.square_word_dropout;
    recorded.number_values = m.config.number_values;
    recorded.embed = m.config.embed;
    recorded.hidden = m.config.hidden;
    recorded.fc = m.config.fc;
    auto describe = [](learn::GroundingKind k, int64_t steps, const learn::GroundingTrainConfig& r) {
      std::ostringstream os;
      os << learn::GroundingKindName(k) << ", " << steps << " steps, coordinate scale " << r.coordinate_scale << ", squares "
         << r.centred_squares << " (" << learn::SquareSamplingName(r.square_sampling) << ", word dropout " << r.square_word_dropout
         << ", number values " << r.number_values << "), widths " << r.embed << " / " << r.hidden << " / " << r.fc;
      return os.str();
    };
    const std::string have = describe(m.config.kind, m.steps, recorded), want = describe(kind, c.steps, c);
    if (have != want)
      throw std::runtime_error(file.string() + ": trained by another recipe (" + have + "; this table's: " + want +
                               "); move it away, with the folders of the models that read it, to retrain them");
    const std::lock_guard<std::mutex> lock(fingerprints_mu_);
    grounding_fingerprints_[file] = learn::GroundingFingerprint(m);
  }

  void Pair(const std::string& family, int seed, PairRecipe r) {
    if (!Needs(family)) return;
    const fs::path dir = Dir(family, seed);
    const std::string id = dir.filename().string();
    std::vector<std::string> depends;
    if (!r.grounding.empty()) depends.push_back(grounding_steps_.at(r.grounding));
    if (!r.init_dir.empty()) depends.push_back(r.init_dir.filename().string());
    const double cost = r.config.epochs * PairEpochCoreSeconds(family);
    Step(id, id, std::move(depends), cost, [dir] { return learn::ModelDir(dir).Trained(); },
         [this, r, dir] { return PairCached(r, dir); },
         [this, r, dir](size_t index, learn::CoreShare* cores) {
           PairRecipe on_cores = r;
           on_cores.config.cores = cores;
           TrainPair(on_cores, data_, dir, &progress_, index);
           progress_.Finish(index);
         });
  }

  // Whether the pair in `dir` is there, trained by this recipe: when its step's turn comes, with
  // the checks below (the plan goes by its files alone: a grounding model it reads may not exist yet).
  bool PairCached(const PairRecipe& r, const fs::path& dir) {
    bool trained = learn::ModelDir(dir).Trained();
    if (!trained) return false;
    const std::array<learn::BaselineModel, 2> models = LoadTrainedPair(r, dir);
    if (!r.grounding.empty()) {
      // An advice pair reads a frozen grounding model: it must be the table's current one.
      uint32_t want = 0;
      {
        const std::lock_guard<std::mutex> lock(fingerprints_mu_);
        auto [at, fresh] = grounding_fingerprints_.try_emplace(r.grounding, 0u);
        if (fresh) at->second = learn::GroundingFingerprint(learn::LoadGroundingModel(r.grounding));
        want = at->second;
      }
      for (const auto q : learn::kQuantities) {
        const uint32_t have = models[static_cast<size_t>(q)].grounding_fingerprint;
        if (have != want)
          throw std::runtime_error(dir.string() + ": trained with another grounding model than " + r.grounding.string() +
                                   " (fingerprint " + std::to_string(have) + ", the file's " + std::to_string(want) +
                                   "); move it away to retrain it");
      }
    }
    // With its checkpoints there, a cached pair must be a finished run of this very recipe (every
    // option and the seed, as the trainer's identity has them, M6's first iteration the M2 pair
    // there now, and every epoch done); without them (models copied in), the checks around are
    // what there is.
    const learn::ModelDir layout(dir);
    if (fs::exists(layout.Checkpoint(learn::Quantity::kSource)) || fs::exists(layout.Checkpoint(learn::Quantity::kTarget))) {
      trained = FinishedPair(r, data_, dir);  // false: epochs remain, resumed by the step
    }
    if (trained && r.protocol == learn::AdviceProtocol::kNone) {
      // A pair trained by another recipe (an earlier version's masked M2) is not silently reused.
      for (const auto q : learn::kQuantities) {
        const learn::BaselineConfig& have = models[static_cast<size_t>(q)].config;
        const learn::BaselineConfig& want = r.config.model;
        const auto objective = r.config.auto_model ? learn::HeadObjective::kReferenceMixture : learn::HeadObjective::kRegression;
        if (have.absent_slots != want.absent_slots || have.loss_scale != want.loss_scale ||
            have.board_features != want.board_features || have.objective != objective)
          throw std::runtime_error(dir.string() + ": trained with another recipe (absent slots " +
                                   learn::AbsentSlotsName(have.absent_slots) + ", loss scale " + std::to_string(have.loss_scale) +
                                   "; this table's is " + learn::AbsentSlotsName(want.absent_slots) + ", " +
                                   std::to_string(want.loss_scale) + "); move it away to retrain it");
      }
    }
    return trained;
  }

  // Whether the region classifiers in `dir` are there, when the step's turn comes: each loaded
  // (checksums), so a file cut or overwritten after training is named here rather than taken as
  // done and failing only when the tables are assembled.
  bool RegionsCached(const fs::path& dir) const {
    const learn::ModelDir layout(dir);
    if (!layout.RegionsTrained()) return false;
    try {
      for (const auto q : learn::kQuantities) learn::LoadRegionClassifier(layout.RegionClassifier(q));
    } catch (const std::exception& e) {
      throw std::runtime_error(std::string(e.what()) + " (a file of the trained region classifiers in " + dir.string() +
                               ": move that folder away to retrain them)");
    }
    return true;
  }

  // The table's work: every step its selected rows need, in the order the plan lists them.
  void BuildSteps() {
    // The grounding models train on one thread each, beside the pairs (the squares' model, the
    // longest single job, is read only by M9).
    const learn::GroundingTrainConfig rg = GroundingRecipe(GroundingFamily::kQuadrants, Scale::kPaper, o_.grounding_steps),
                                      sg = GroundingRecipe(GroundingFamily::kSquares, Scale::kPaper, o_.grounding_steps),
                                      cg = GroundingRecipe(GroundingFamily::kCorrective, Scale::kPaper, o_.grounding_steps);
    const std::vector<std::tuple<std::string, learn::GroundingKind, learn::GroundingTrainConfig, fs::path>> groundings = {
        {"restrictive grounding", learn::GroundingKind::kRestrictive, rg, GroundingFile(learn::GroundingKind::kRestrictive)},
        {"input-specific-square grounding", learn::GroundingKind::kRestrictive, sg, SquaresFile()},
        {"corrective grounding", learn::GroundingKind::kCorrective, cg, GroundingFile(learn::GroundingKind::kCorrective)}};
    const char* grounding_ids[] = {"grounding-restrictive", "grounding-squares", "grounding-corrective"};  // in the plan
    // Which families read each grounding model (through their recipe's file).
    const std::vector<std::vector<std::string>> readers = {{"m5", "m5board"}, {"m9", "m9board"}, {"m6"}};
    for (size_t g = 0; g < groundings.size(); ++g) {
      const auto& [what, kind, config, file] = groundings[g];
      if (std::none_of(readers[g].begin(), readers[g].end(), [&](const std::string& f) { return Needs(f); })) continue;
      grounding_steps_[file] = grounding_ids[g];
      const double per_step = file == SquaresFile()                      ? kSquaresStepCoreSeconds
                              : kind == learn::GroundingKind::kCorrective ? kCorrectiveStepCoreSeconds
                                                                          : kRestrictiveStepCoreSeconds;
      Step(what, grounding_ids[g], {}, config.steps * per_step, [file = file] { return fs::exists(file); },
           [this, kind = kind, config = config, file = file] {
             if (!fs::exists(file)) return false;
             CheckGroundingRecipe(file, kind, config);
             return true;
           },
           [this, kind = kind, config = config, file = file](size_t index, learn::CoreShare* cores) {
             const learn::CoreTurn turn(cores, learn::Quantity::kSource);  // one thread
             TrainGroundingFile(kind, config, file, &cancel_, &progress_, index);
             progress_.Finish(index);
           });
    }
    const fs::path restrictive = GroundingFile(learn::GroundingKind::kRestrictive),
                   corrective = GroundingFile(learn::GroundingKind::kCorrective);
    for (int s = 1; s <= o_.seeds; ++s) {
      Pair("m2", s, PaperRecipe(Family::kM2, s));
      if (o_.board) Pair("board", s, PaperRecipe(Family::kM2Board, s));
      Pair("m4", s, PaperRecipe(Family::kM4, s));
      Pair("m5", s, PaperRecipe(Family::kM5, s, restrictive));
      if (o_.board) Pair("m5board", s, PaperRecipe(Family::kM5Board, s, restrictive));
      Pair("m6", s, PaperRecipe(Family::kM6, s, corrective, Dir("m2", s)));
      Pair("auto", s, PaperRecipe(Family::kAuto, s));
      const fs::path rd = Dir("regions", s);
      const learn::RegionTrainConfig rc = RegionsRecipe(Scale::kPaper, s, o_.threads, o_.epochs);
      if (Needs("regions"))
        Step(rd.filename().string(), rd.filename().string(), {}, rc.epochs * PairEpochCoreSeconds("regions"),
             [rd] { return learn::ModelDir(rd).RegionsTrained(); }, [this, rd] { return RegionsCached(rd); },
             [this, rc, rd](size_t index, learn::CoreShare* cores) {
               learn::RegionTrainConfig on_cores = rc;
               on_cores.cores = cores;
               TrainRegions(on_cores, data_, rd, &progress_, index);
               progress_.Finish(index);
             });
    }
    for (int s = 1; s <= o_.seeds; ++s) {
      Pair("m9", s, PaperRecipe(Family::kM9, s, SquaresFile()));
      if (o_.board) Pair("m9board", s, PaperRecipe(Family::kM9Board, s, SquaresFile()));
    }
  }

  TableOptions o_;
  fs::path models_;
  std::mutex fingerprints_mu_;                           // the steps' jobs check them on their threads
  std::map<fs::path, uint32_t> grounding_fingerprints_;  // of the grounding files the pairs read
  std::map<fs::path, std::string> grounding_steps_;      // each grounding file's step in the plan
  WorkPlan plan_{"table", {}, {}};                        // the steps as the plan writes them (steps_, planned)
  std::vector<std::string> table_command_;                // TableCommand(o_), once
  std::atomic<bool> cancel_{false};  // raised when a step fails: the others stop at their next report
  std::vector<TableStep> steps_;                          // the work, built once (BuildSteps)
  Splits data_;
  learn::Split test_;
  TrainingProgress progress_{stdout};
  std::chrono::steady_clock::time_point run_start_;
};

}  // namespace

void RunTable(const TableOptions& options) {
  if (options.seeds < 1) throw std::invalid_argument("--seeds must be at least 1");
  CheckPlanFlags(options.plan, options.step, options.train);
  // Two tables on one folder would train the same models twice; the steps of one plan run at once
  // on one folder, each locking its own output (TrainPair, TrainRegions, TrainGroundingFile).
  std::optional<DirectoryLock> lock;
  if (options.step.empty()) lock.emplace(options.out);
  Table(options).Run();
}

}  // namespace blocks::tools
