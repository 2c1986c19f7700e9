#include "table.h"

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
#include "cli_util.h"
#include "error_rows.h"
#include "recipes.h"
#include "run_progress.h"
#include "step_scheduler.h"
#include "test_ledger.h"
#include "work_plan.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using learn::Quantity;
using nlohmann::json;

namespace {

// The recipes (docs/RESULTS.md has the choices behind each number).
constexpr int kM6Epochs = 30;       // the second iteration
// Families whose dev error bottoms out early train fewer than the default 60 epochs. In the 60-epoch
// table of 2026-12-16 (3 seeds) their dev-best epochs were at most: M4 9, M5 7, M5-board 17, auto 20,
// with dev error rising after (M5 dev mean 2.73-2.79 at its best, 3.29-3.49 at epoch 20). Past the
// best epoch an epoch changes nothing the table keeps, so within these caps the models are
// bit-identical to the 60-epoch ones; a cached run trained longer is accepted only if its best
// epoch is within the cap (FinishedRun).
constexpr int kM4Epochs = 20;
constexpr int kM5Epochs = 20;
constexpr int kM5BoardEpochs = 30;  // (auto's cap, kAutoEpochs, is in recipes.h, shared with cv)
constexpr double kM9Jitter = 0.4;   // m; chosen on dev (seed 1, mean of the four +follow numbers: 3.55 vs 3.60 at 0, board-aware 2.96 vs 3.08); RESULTS

struct MeanSd {
  double mean = 0, sd = 0;
};
// A spread over seeds as JSON: null for one seed, which has none (0 would read as "no spread").
json SdJson(double sd, size_t seeds) { return seeds > 1 ? json(sd) : json(nullptr); }
// " ± SD" for the tables, or nothing for one seed.
std::string SpreadText(const json& sd, double scale = 1.0, int digits = 2) {
  if (sd.is_null()) return "";
  char buf[48];
  std::snprintf(buf, sizeof buf, " ± %.*f", digits, scale * sd.get<double>());
  return buf;
}

MeanSd Stat(const std::vector<double>& v) {
  MeanSd s;
  for (double x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  if (v.size() > 1) {
    double sq = 0;
    for (double x : v) sq += (x - s.mean) * (x - s.mean);
    s.sd = std::sqrt(sq / static_cast<double>(v.size() - 1));  // sample sd
  }
  return s;
}

// One row of Table 1: a model family, the protocol it is evaluated with, and whether the agent
// follows its advice.
struct RowSpec {
  const char* row;      // the paper's row id
  const char* variant;  // network, +follow, board-aware network, board-aware +follow
  const char* family;   // model directory prefix (DIR/models/FAMILY-seedS)
  agent::Protocol protocol;
  bool follow;
  bool regions;  // needs the region classifiers of the seed
  bool advisor = false;  // the seed's no-person pair (auto) self-generates the advice (M7-M9)
};

class Table {
 public:
  explicit Table(const TableOptions& o) : o_(o), models_(o.out / "models") {}

  void Run() {
    const auto t0 = std::chrono::steady_clock::now();
    const auto data_dir = ResolveData(o_.data);
    // The steps are counted first (with their costs, for the whole run's ETA), then run.
    planning_ = true;
    TrainAll();
    planning_ = false;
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
    run_start_ = std::chrono::steady_clock::now();
    jobs_.assign(plan_.steps.size(), {});
    TrainAll();  // each step's job, run below once the steps it reads are done
    progress_.StopWhen(&cancel_);
    RunPlanSteps(plan_, jobs_, o_.threads, &cancel_);
    progress_.End();
    BLOCKS_CHECK(step_ == static_cast<int>(progress_.run().steps()), "table: planned and run steps differ");
    const double trained = Since(t0);
    if (!o_.step.empty()) {
      std::printf("step %s done (%s)\n", o_.step.c_str(), FormatDuration(trained).c_str());
      return;
    }
    if (!o_.rows.empty()) {
      // Some rows only: their own files, so a whole table in the same folder is not overwritten.
      const json t1 = Rows().empty() ? json(nullptr) : Table1();
      const json t2 = Table2Selected() ? Table2() : json(nullptr);
      AppendLedgerAndShow();
      const std::string md = Markdown(t1, t2);
      std::string wrote;
      if (!t1.is_null()) {
        learn::WriteFileAtomic(o_.out / "table1_rows.json", t1.dump(2) + "\n");
        wrote += "table1_rows.json, ";
      }
      if (!t2.is_null()) {
        learn::WriteFileAtomic(o_.out / "table2_rows.json", t2.dump(2) + "\n");
        wrote += "table2_rows.json, ";
      }
      learn::WriteFileAtomic(o_.out / "tables_rows.md", md);
      std::printf("\n%s\nwrote %s/%stables_rows.md (%s training, %s in all)\n", md.c_str(), o_.out.c_str(), wrote.c_str(),
                  FormatDuration(trained).c_str(), FormatDuration(Since(t0)).c_str());
      return;
    }
    const json t1 = Table1();
    const json t2 = Table2();
    AppendLedgerAndShow();
    learn::WriteFileAtomic(o_.out / "table1.json", t1.dump(2) + "\n");
    learn::WriteFileAtomic(o_.out / "table2.json", t2.dump(2) + "\n");
    const std::string md = Markdown(t1, t2);
    learn::WriteFileAtomic(o_.out / "tables.md", md);
    std::printf("\n%s\nwrote %s/table1.json, table2.json, tables.md (%s training, %s in all)\n", md.c_str(), o_.out.c_str(),
                FormatDuration(trained).c_str(), FormatDuration(Since(t0)).c_str());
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

  // --plan: the steps as DIR/plan/ (tools/work_plan.h), nothing trained.
  void WritePlan() {
    WritePlanAndSay(plan_, o_.out / "plan");
  }

  // A step of the recipe: skipped when its output is there. While planning, only counted (with
  // its cost, core-seconds; `done` as its files say); then its job, which the scheduler runs once
  // the steps it reads are done (tools/step_scheduler.h), with the whole run's progress: `done`
  // (the cache's checks, which may read those steps' files) and then, unless cached, `train` with
  // the step's index in `progress_` (to report its share done and its end) and its share of the
  // cores. `id` names the step in the plan (--plan, --step), `depends` the steps it reads.
  using TrainFn = std::function<void(size_t, learn::CoreShare*)>;
  void Step(const std::string& what, const std::string& id, std::vector<std::string> depends, double cost,
            std::function<bool()> done, TrainFn train) {
    if (planning_) {
      const bool cached = done();
      progress_.Plan(what, cost, cached, OtherStep(id) ? StepOwner::kElsewhere : StepOwner::kThisRun);
      plan_.steps.push_back({id, std::move(depends), cost, cached, PlanCommand({"--step", id})});
      return;
    }
    if (OtherStep(id)) {
      ++step_;
      return;
    }
    const size_t index = static_cast<size_t>(step_++);
    RunProgress& run = progress_.run();
    BLOCKS_CHECK(index < run.steps() && run.name(index) == what && plan_.steps[index].name == id,
                 "table step " + what + " was not planned there");
    jobs_[index] = [this, what, index, done = std::move(done), train = std::move(train)](learn::CoreShare* cores) {
      const bool cached = done();
      if (!cached && !o_.train)
        throw std::runtime_error(what + " is not trained yet in " + models_.string() + " (run without --no-train)");
      progress_.StepStarts(index, what, cached, Since(run_start_));
      if (!cached) train(index, cores);
    };
  }

  // `epochs`: the family's own (0: the trainer's default); --epochs overrides every family's.
  learn::TrainConfig Base(int seed, const char* name, int epochs = 0) const {
    learn::TrainConfig c;
    c.name = name;
    c.seed = static_cast<uint64_t>(seed);
    c.threads = o_.threads;
    if (epochs > 0) c.epochs = epochs;
    if (o_.epochs > 0) c.epochs = o_.epochs;
    return c;
  }

  // The model families the selected rows evaluate, with what they are trained from (M6 continues M2).
  bool Needs(const std::string& family) const {
    if (o_.rows.empty()) return true;
    if (Table2Selected() && (family == "m2" || family == "auto" || family == "regions")) return true;
    for (const RowSpec& r : Rows()) {
      if (r.family == family || (family == "regions" && r.regions) || (family == "auto" && r.advisor)) return true;
      if (family == "m2" && std::string(r.family) == "m6") return true;
    }
    return false;
  }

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
    Step(id, id, std::move(depends), cost, [this, r, dir] { return PairCached(r, dir); },
         [this, r, dir](size_t index, learn::CoreShare* cores) {
           PairRecipe on_cores = r;
           on_cores.config.cores = cores;
           TrainPair(on_cores, data_, dir, &progress_, index);
           progress_.Finish(index);
         });
  }

  // Whether the pair in `dir` is there, trained by this recipe. While planning, as its files say
  // (a grounding model it reads may not exist yet); when its step runs, with the checks below.
  bool PairCached(const PairRecipe& r, const fs::path& dir) {
    bool trained = learn::ModelDir(dir).Trained();
    if (planning_ || !trained) return trained;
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

  // Whether the region classifiers in `dir` are there: as their files say while planning; when the
  // step runs, each loaded (checksums), so a file cut or overwritten after training is named here
  // rather than taken as done and failing only when the tables are assembled.
  bool RegionsCached(const fs::path& dir) const {
    const learn::ModelDir layout(dir);
    if (planning_ || !layout.RegionsTrained()) return layout.RegionsTrained();
    try {
      for (const auto q : learn::kQuantities) learn::LoadRegionClassifier(layout.RegionClassifier(q));
    } catch (const std::exception& e) {
      throw std::runtime_error(std::string(e.what()) + " (a file of the trained region classifiers in " + dir.string() +
                               ": move that folder away to retrain them)");
    }
    return true;
  }

  int Steps(int recipe) const { return o_.grounding_steps > 0 ? o_.grounding_steps : recipe; }

  void TrainAll() {
    // The grounding models train on one thread each, beside the pairs (the squares' model, the
    // longest single job, is read only by M9).
    learn::GroundingTrainConfig rg = QuadrantGroundingRecipe(), sg = SquaresGroundingRecipe(), cg = CorrectiveGroundingRecipe();
    for (learn::GroundingTrainConfig* c : {&rg, &sg, &cg}) c->steps = Steps(c->steps);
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
      const bool cached = fs::exists(file);
      grounding_steps_[file] = grounding_ids[g];
      if (cached && !planning_) CheckGroundingRecipe(file, kind, config);
      const double per_step = file == SquaresFile()                      ? kSquaresStepCoreSeconds
                              : kind == learn::GroundingKind::kCorrective ? kCorrectiveStepCoreSeconds
                                                                          : kRestrictiveStepCoreSeconds;
      Step(what, grounding_ids[g], {}, config.steps * per_step, [cached] { return cached; },
           [this, kind = kind, config = config, file = file](size_t index, learn::CoreShare* cores) {
             const learn::CoreTurn turn(cores, learn::Quantity::kSource);  // one thread
             TrainGroundingFile(kind, config, file, &cancel_, &progress_, index);
             progress_.Finish(index);
           });
    }
    for (int s = 1; s <= o_.seeds; ++s) {
      Pair("m2", s, NoAdviceRecipe(NoAdviceFamily::kM2, s, o_.threads, o_.epochs));
      if (o_.board) Pair("board", s, NoAdviceRecipe(NoAdviceFamily::kM2Board, s, o_.threads, o_.epochs));
      Pair("m4", s, {Base(s, "M4", kM4Epochs), learn::AdviceProtocol::kM4, {}, {}});
      Pair("m5", s, {Base(s, "M5", kM5Epochs), learn::AdviceProtocol::kM5, GroundingFile(learn::GroundingKind::kRestrictive), {}});
      if (o_.board) {
        PairRecipe b{Base(s, "M5-board", kM5BoardEpochs), learn::AdviceProtocol::kM5,
                     GroundingFile(learn::GroundingKind::kRestrictive), {}};
        b.config.model.board_features = kBoardFeatures;
        Pair("m5board", s, b);
      }
      PairRecipe m6{Base(s, "M6", kM6Epochs), learn::AdviceProtocol::kM6, GroundingFile(learn::GroundingKind::kCorrective),
                    Dir("m2", s)};
      m6.config.advise_when_wrong = true;
      Pair("m6", s, m6);
      Pair("auto", s, NoAdviceRecipe(NoAdviceFamily::kAuto, s, o_.threads, o_.epochs));
      const fs::path rd = Dir("regions", s);
      learn::RegionTrainConfig rc;
      rc.seed = static_cast<uint64_t>(s);
      rc.threads = o_.threads;
      if (o_.epochs > 0) rc.epochs = o_.epochs;
      if (Needs("regions"))
        Step(rd.filename().string(), rd.filename().string(), {}, rc.epochs * PairEpochCoreSeconds("regions"),
             [this, rd] { return RegionsCached(rd); },
             [this, rc, rd](size_t index, learn::CoreShare* cores) {
               learn::RegionTrainConfig on_cores = rc;
               on_cores.cores = cores;
               TrainRegions(on_cores, data_, rd, &progress_, index);
               progress_.Finish(index);
             });
    }
    for (int s = 1; s <= o_.seeds; ++s) {
      PairRecipe m9{Base(s, "M9"), learn::AdviceProtocol::kM5, SquaresFile(), {}};
      m9.config.centred_squares = true;
      m9.config.square_jitter = kM9Jitter;
      Pair("m9", s, m9);
      if (o_.board) {
        PairRecipe b = m9;
        b.config.name = "M9-board";
        b.config.model.board_features = kBoardFeatures;
        Pair("m9board", s, b);
      }
    }
  }

  std::vector<RowSpec> Rows() const {
    using agent::Protocol;
    std::vector<RowSpec> r = {
        {"M2", "network", "m2", Protocol::kNone, false, false},
        {"M4", "network", "m4", Protocol::kRestrictive, false, false},
        {"M5", "network", "m5", Protocol::kRestrictive, false, false},
        {"M5", "+follow", "m5", Protocol::kRestrictive, true, false},
        {"M6", "network", "m6", Protocol::kCorrective, false, false},
        {"M6", "+follow", "m6", Protocol::kCorrective, true, false},
        {"M7", "network", "m5", Protocol::kRetry, false, true},
        {"M7", "+follow", "m5", Protocol::kRetry, true, true},
        {"M8", "network", "m5", Protocol::kTopTwo, false, true},
        {"M8", "+follow", "m5", Protocol::kTopTwo, true, true},
        {"M9", "network", "m9", Protocol::kInputSpecific, false, false},
        {"M9", "+follow", "m9", Protocol::kInputSpecific, true, false},
        {"auto", "network, no person", "auto", Protocol::kNone, false, false},
    };
    if (o_.board) AddAfterRow(&r, {
        {"M2", "board-aware network", "board", Protocol::kNone, false, false},
        {"M5", "board-aware network", "m5board", Protocol::kRestrictive, false, false},
        {"M5", "board-aware +follow", "m5board", Protocol::kRestrictive, true, false},
        {"M7", "board-aware network", "m5board", Protocol::kRetry, false, true},
        {"M7", "board-aware +follow", "m5board", Protocol::kRetry, true, true},
        {"M8", "board-aware network", "m5board", Protocol::kTopTwo, false, true},
        {"M8", "board-aware +follow", "m5board", Protocol::kTopTwo, true, true},
        {"M9", "board-aware network", "m9board", Protocol::kInputSpecific, false, false},
        {"M9", "board-aware +follow", "m9board", Protocol::kInputSpecific, true, false},
    });
    // The self-generated protocols with the no-person model as the advisor (this project): its
    // quadrant mass ranks the quadrants (M7, M8) and its prediction centres the square (M9).
    struct SelfGenerated {
      const char* row;
      Protocol protocol;
      const char* family;  // the advised network's, faithful and board-aware
      const char* board;
    };
    const SelfGenerated self_generated[] = {{"M7", Protocol::kRetry, "m5", "m5board"},
                                            {"M8", Protocol::kTopTwo, "m5", "m5board"},
                                            {"M9", Protocol::kInputSpecific, "m9", "m9board"}};
    std::vector<RowSpec> advised;
    for (const SelfGenerated& g : self_generated) {
      advised.push_back({g.row, "auto-advised network", g.family, g.protocol, false, false, true});
      advised.push_back({g.row, "auto-advised +follow", g.family, g.protocol, true, false, true});
      if (!o_.board) continue;
      advised.push_back({g.row, "board-aware auto-advised network", g.board, g.protocol, false, false, true});
      advised.push_back({g.row, "board-aware auto-advised +follow", g.board, g.protocol, true, false, true});
    }
    AddAfterRow(&r, advised);
    return Selected(r);
  }

  // Each of `extra` after the last row of its row id.
  static void AddAfterRow(std::vector<RowSpec>* r, const std::vector<RowSpec>& extra) {
    for (const RowSpec& b : extra) {
      size_t at = 0;
      for (size_t i = 0; i < r->size(); ++i)
        if (std::string((*r)[i].row) == b.row) at = i + 1;
      r->insert(r->begin() + static_cast<std::ptrdiff_t>(at), b);
    }
  }

  // Table 2 (A1-A3) is among the selected rows ("A"), or every row is.
  bool Table2Selected() const { return o_.rows.empty() || std::find(o_.rows.begin(), o_.rows.end(), "A") != o_.rows.end(); }

  std::vector<RowSpec> Selected(std::vector<RowSpec> r) const {
    if (o_.rows.empty()) return r;
    std::erase_if(r, [&](const RowSpec& spec) { return std::find(o_.rows.begin(), o_.rows.end(), spec.row) == o_.rows.end(); });
    return r;
  }

  static const char* RowName(const std::string& row) {
    static const std::map<std::string, const char*> kNames = {
        {"M1", "Bisk et al. (2016)"},        {"M2", "baseline (Bisk et al. 2016)"},
        {"M4", "restrictive advice, no pre-training"}, {"M5", "4-region restrictive advice"},
        {"M6", "corrective advice"},         {"M7", "4-region retry advice"},
        {"M8", "2-region self-generated advice"}, {"M9", "input-specific self-generated advice"},
        {"auto", "no person in the loop (this project; paper column: Tan & Bansal 2018)"}};
    return kNames.at(row);
  }

  static json PaperJson(const std::string& row) {
    const auto p = FindPaperRow(row);
    auto value = [](double v) { return std::isnan(v) ? json(nullptr) : json(v); };  // not published
    return {{"source", {{"median", value(p->source_median)}, {"mean", value(p->source_mean)}}},
            {"target", {{"median", value(p->target_median)}, {"mean", value(p->target_mean)}}}};
  }

  // One row's models of one seed on test.
  struct SeedScore {
    double median[2] = {0, 0}, mean[2] = {0, 0};  // by learn::Quantity
    std::vector<double> errors[2];                // per test instruction (the intervals)
    int advised = 0, retried = 0, unfollowable = 0;
    LedgerModel models;  // what was read (the test ledger)
  };
  SeedScore Score(const RowSpec& spec, int s) const {
    agent::LoadOptions lo;
    if (spec.regions) lo.regions_dir = Dir("regions", s).string();
    if (spec.advisor) lo.advisor_dir = Dir("auto", s).string();
    const agent::ModelSet models = agent::ModelSet::Load(Dir(spec.family, s), lo);
    agent::PairRun run;  // the one seeding rule (run seed 1: the person's sentences seeded 1 and 2)
    run.protocol = spec.protocol;
    run.follow.enabled = spec.follow;
    agent::PairEval ev = agent::EvaluatePair(models, test_, run);
    SeedScore r;
    r.models = {Dir(spec.family, s), models.Fingerprint()};
    r.retried = ev.retried;
    r.advised = ev.advised;
    for (const auto q : learn::kQuantities) {
      const int i = static_cast<int>(q);
      agent::CoordinateEval& c = q == Quantity::kSource ? ev.source : ev.target;
      r.median[i] = c.error.median;
      r.mean[i] = c.error.mean;
      r.errors[i] = std::move(c.errors);
      r.unfollowable += c.unfollowable;
    }
    return r;
  }

  json Table1() {
    json rows = json::array();
    rows.push_back({{"row", "M1"}, {"variant", "paper"}, {"name", RowName("M1")}, {"paper", PaperJson("M1")}, {"ours", nullptr}});
    // Every (row, seed) is independent: evaluated on the table's threads, gathered in order.
    const std::vector<RowSpec> specs = Rows();
    const auto seeds = static_cast<size_t>(o_.seeds);
    std::vector<SeedScore> scores(specs.size() * seeds);
    std::atomic<size_t> done{0};
    const auto t0 = std::chrono::steady_clock::now();
    RunParallel(scores.size(), o_.threads, [&](size_t j) {
      scores[j] = Score(specs[j / seeds], static_cast<int>(j % seeds) + 1);
      const size_t n = ++done;
      const double t = Since(t0);
      std::printf("evaluated %zu/%zu (row %s %s, seed %zu)  ETA %s\n", n, scores.size(), specs[j / seeds].row,
                  specs[j / seeds].variant, j % seeds + 1, FormatDuration(t / static_cast<double>(n) * static_cast<double>(scores.size() - n)).c_str());
      std::fflush(stdout);
    });
    // The intervals (seeds averaged within each draw of moves) and each row's paired difference
    // against its reference row, on the table's threads.
    const auto t_intervals = std::chrono::steady_clock::now();
    const learn::Clusters clusters = learn::MoveClusters(test_);
    auto errors_of = [&](size_t r, int q) {
      std::vector<std::vector<double>> by_seed;
      for (size_t s = 0; s < seeds; ++s) by_seed.push_back(scores[r * seeds + s].errors[q]);
      return by_seed;
    };
    std::vector<int> reference(specs.size(), -1);
    for (size_t r = 0; r < specs.size(); ++r)
      if (const auto ref = Reference(specs[r]))
        for (size_t k = 0; k < specs.size(); ++k)
          if (specs[k].row == ref->first && specs[k].variant == ref->second) reference[r] = static_cast<int>(k);
    std::vector<learn::ErrorEstimate> estimates(specs.size() * 2);
    std::vector<learn::Difference> differences(specs.size() * 2);
    RunParallel(specs.size() * 2, o_.threads, [&](size_t j) {
      const size_t r = j / 2;
      const int q = static_cast<int>(j % 2);
      estimates[j] = learn::BootstrapErrors(errors_of(r, q), clusters);
      if (reference[r] >= 0) differences[j] = learn::BootstrapDifference(errors_of(r, q), errors_of(static_cast<size_t>(reference[r]), q), clusters);
    });
    const double interval_seconds = Since(t_intervals);
    const fs::path ledger = TestLedgerFile(Dir("m2", 1));
    for (size_t r = 0; r < specs.size(); ++r) {
      const RowSpec& spec = specs[r];
      std::map<std::string, std::vector<double>> v;  // source.median, ...
      std::vector<double> advised, retries, unfollowable;
      std::vector<std::string> fingerprints;
      for (size_t s = 0; s < seeds; ++s) {
        const SeedScore& sc = scores[r * seeds + s];
        for (const auto q : learn::kQuantities) {
          v[std::string(learn::QuantityName(q)) + ".median"].push_back(sc.median[static_cast<int>(q)]);
          v[std::string(learn::QuantityName(q)) + ".mean"].push_back(sc.mean[static_cast<int>(q)]);
        }
        advised.push_back(sc.advised);
        retries.push_back(sc.retried);
        unfollowable.push_back(sc.unfollowable);
        fingerprints.push_back(sc.models.fingerprint);
        ledger_models_.push_back(sc.models);
      }
      json ours;
      for (const char* q : {"source", "target"}) {
        const MeanSd med = Stat(v[std::string(q) + ".median"]), mean = Stat(v[std::string(q) + ".mean"]);
        const learn::ErrorEstimate& e = estimates[r * 2 + (std::string(q) == "source" ? 0 : 1)];
        ours[q] = {{"median", med.mean}, {"mean", mean.mean}, {"median_sd", SdJson(med.sd, seeds)}, {"mean_sd", SdJson(mean.sd, seeds)},
                   {"median_ci95", IntervalJson(e.median_ci)}, {"mean_ci95", IntervalJson(e.mean_ci)},
                   {"per_seed", {{"median", v[std::string(q) + ".median"]}, {"mean", v[std::string(q) + ".mean"]}}}};
      }
      json row = {{"row", spec.row}, {"variant", spec.variant}, {"name", RowName(spec.row)}, {"paper", PaperJson(spec.row)},
                  {"ours", ours}, {"advised", Stat(advised).mean}, {"seeds", o_.seeds}};
      if (spec.protocol == agent::Protocol::kRetry) row["retries"] = Stat(retries).mean;
      // Advice the grounding model placed on no point of the board, not followed (AdvisedStep): a
      // count per seed where there was any, so that the rows without it keep their bytes.
      if (std::any_of(unfollowable.begin(), unfollowable.end(), [](double n) { return n > 0; })) row["unfollowable"] = unfollowable;
      if (reference[r] >= 0) {
        const RowSpec& ref = specs[static_cast<size_t>(reference[r])];
        json d = {{"against", std::string(ref.row) + " " + ref.variant}};
        for (const char* q : {"source", "target"}) {
          d[q] = DifferenceJson(differences[r * 2 + (std::string(q) == "source" ? 0 : 1)]);
        }
        row["difference"] = d;
      }
      rows.push_back(row);
      const int reads = CountTestReads(ledger, fingerprints);
      shown_ += StrPrintf("%-4s %-32s source %.2f / %.2f  target %.2f / %.2f  advised %.0f; test read %d time%s before\n",
                          spec.row, spec.variant, ours["source"]["median"].get<double>(), ours["source"]["mean"].get<double>(),
                          ours["target"]["median"].get<double>(), ours["target"]["mean"].get<double>(), Stat(advised).mean,
                          reads, reads == 1 ? "" : "s");
      ledger_rows_.push_back(LedgerRow(std::string(spec.row) + " " + spec.variant,
                                       {.mean = Stat(v["source.mean"]).mean, .median = Stat(v["source.median"]).mean},
                                       {.mean = Stat(v["target.mean"]).mean, .median = Stat(v["target.median"]).mean}));
    }
    std::printf("intervals and paired differences (%d draws over %zu moves): %.2f s\n", learn::BootstrapOptions{}.draws,
                clusters.size(), interval_seconds);
    std::fflush(stdout);
    return {{"split", "test"}, {"n", test_.examples.size()}, {"moves", clusters.size()}, {"rows", rows}};
  }

  // The row a row's paired difference is taken against: board-aware against faithful, auto-advised
  // against the paper's advisor, +follow against the network alone, auto against the board-aware
  // M2 (the faithful one without board rows), every other network against M2. None for M2.
  std::optional<std::pair<std::string, std::string>> Reference(const RowSpec& spec) const {
    std::string v = spec.variant;
    for (const std::string prefix : {"board-aware ", "auto-advised "})
      if (v.rfind(prefix, 0) == 0) return std::pair{std::string(spec.row), v.substr(prefix.size())};
    if (v == "+follow") return std::pair{std::string(spec.row), std::string("network")};
    if (std::string(spec.row) == "auto") return std::pair{std::string("M2"), std::string(o_.board ? "board-aware network" : "network")};
    if (std::string(spec.row) == "M2") return std::nullopt;
    return std::pair{std::string("M2"), std::string("network")};
  }

  json Table2() {
    std::vector<const learn::Example*> exs;
    for (const auto& ex : test_.examples) exs.push_back(&ex);
    // Two classifiers: the paper's (A1, A2), with A3 around M2's prediction; and the no-person
    // model (auto, this project): its quadrant mass (A1, A2), A3 around its own prediction.
    enum Variant { kPaper, kAuto };
    // Seeds on the table's threads; each writes its own map, gathered in seed order.
    std::vector<std::map<std::string, double>> by_seed(static_cast<size_t>(o_.seeds));  // "A1.source.0", ...
    // Per instruction, 1 where the advice holds the gold coordinate (the accuracies' intervals).
    std::vector<std::map<std::string, std::vector<double>>> hits(by_seed.size());
    std::vector<std::array<LedgerModel, 2>> read(by_seed.size());  // by Variant
    RunParallel(by_seed.size(), o_.threads, [&](size_t j) {
      const int s = static_cast<int>(j) + 1;
      agent::LoadOptions with_regions;  // (for the ledger's fingerprint: the classifiers are read below)
      with_regions.regions_dir = Dir("regions", s).string();
      const agent::ModelSet m2 = agent::ModelSet::Load(Dir("m2", s), with_regions);
      const agent::ModelSet au = agent::ModelSet::Load(Dir("auto", s));
      read[j] = {LedgerModel{Dir("m2", s), m2.Fingerprint()}, LedgerModel{Dir("auto", s), au.Fingerprint()}};
      for (const auto q : learn::kQuantities) {
        const auto classifier = learn::LoadRegionClassifier(learn::ModelDir(Dir("regions", s)).RegionClassifier(q));
        for (const Variant v : {kPaper, kAuto}) {
          const agent::QuadrantRanker ranker =
              v == kPaper ? agent::QuadrantRanker(classifier) : agent::QuadrantRanker(au.predictor(q));
          const auto probs = ranker.Probabilities(exs);
          const auto own = agent::PredictUnadvised((v == kPaper ? m2 : au).Coordinate(q), exs);
          int a1 = 0, a2 = 0, a3 = 0;
          const std::string key = std::string(learn::QuantityName(q)) + "." + std::to_string(v);
          std::vector<double>&h1 = hits[j]["A1." + key], &h2 = hits[j]["A2." + key], &h3 = hits[j]["A3." + key];
          for (size_t i = 0; i < exs.size(); ++i) {
            const Eigen::Vector3d& gold = learn::Gold(*exs[i], q);
            const auto ranked = learn::RankedQuadrants(probs[i]);
            const bool top1 = ranked[0].first == learn::QuadrantOf(gold);
            const bool top2 = top1 || ranked[1].first == learn::QuadrantOf(gold);
            const bool square = learn::CentredSquare::Around(own[i].prediction).region().Contains(gold);
            a1 += top1;
            a2 += top2;
            a3 += square;
            h1.push_back(top1);
            h2.push_back(top2);
            h3.push_back(square);
          }
          const double n = static_cast<double>(exs.size());
          by_seed[j]["A1." + key] = a1 / n;
          by_seed[j]["A2." + key] = a2 / n;
          by_seed[j]["A3." + key] = a3 / n;
        }
      }
    });
    std::map<std::string, std::vector<double>> acc;
    for (const auto& seed : by_seed)
      for (const auto& [key, value] : seed) acc[key].push_back(value);
    struct Paper {
      const char* row;
      const char* name;
      double source, target;
      const char* variants[2];
    };
    const Paper paper[] = {
        {"A1", "4 regions, top-1", 0.47, 0.40, {"region classifier", "auto's quadrant mass"}},
        {"A2", "4 regions, top-2", 0.73, 0.70, {"region classifier", "auto's quadrant mass"}},
        {"A3", "4 regions, input-specific (a quadrant-sized square around the baseline's prediction)", 0.67, 0.62,
         {"around M2's prediction", "around auto's prediction"}}};
    const learn::Clusters clusters = learn::MoveClusters(test_);
    const fs::path ledger = TestLedgerFile(Dir("m2", 1));
    for (const Variant v : {kPaper, kAuto}) {
      std::vector<std::string> fingerprints;
      for (const auto& r : read) {
        fingerprints.push_back(r[v].fingerprint);
        ledger_models_.push_back(r[v]);
      }
      const int reads = CountTestReads(ledger, fingerprints);
      std::printf("Table 2, %s: test read %d time%s before\n", v == kPaper ? "region classifier" : "auto's quadrant mass", reads,
                  reads == 1 ? "" : "s");
    }
    json rows = json::array();
    for (const Variant v : {kPaper, kAuto})
      for (const Paper& p : paper) {
        auto of = [&](const char* side) { return acc[std::string(p.row) + "." + side + "." + std::to_string(v)]; };
        // An accuracy is the mean of 0/1 hits: its interval is the mean's, seeds averaged per draw.
        auto ci = [&](const char* side) {
          std::vector<std::vector<double>> by;
          for (const auto& h : hits) by.push_back(h.at(std::string(p.row) + "." + side + "." + std::to_string(v)));
          return IntervalJson(learn::BootstrapErrors(by, clusters).mean_ci);
        };
        const MeanSd s = Stat(of("source")), t = Stat(of("target"));
        rows.push_back({{"row", p.row},
                        {"variant", p.variants[v]},
                        {"name", p.name},
                        {"paper", {{"source", p.source}, {"target", p.target}}},
                        {"ours", {{"source", s.mean}, {"target", t.mean}, {"source_sd", SdJson(s.sd, static_cast<size_t>(o_.seeds))},
                                  {"target_sd", SdJson(t.sd, static_cast<size_t>(o_.seeds))},
                                  {"source_ci95", ci("source")}, {"target_ci95", ci("target")},
                                  {"per_seed", {{"source", of("source")}, {"target", of("target")}}}}},
                        {"seeds", o_.seeds}});
        ledger_rows_.push_back({{"name", std::string(p.row) + " " + p.variants[v]}, {"source", {{"accuracy", s.mean}}},
                                {"target", {{"accuracy", t.mean}}}});
      }
    return {{"split", "test"}, {"n", test_.examples.size()}, {"moves", clusters.size()}, {"rows", rows}};
  }

  // What "ours" is in a table's heading: one seed has no spread to show.
  static std::string OursLabel(const json& t) {
    for (const auto& r : t["rows"])
      if (r.contains("seeds") && r["seeds"] == 1) return "one seed";
    return "mean ± sd over seeds";
  }

  // Either may be null (rows of one table only).
  static std::string Markdown(const json& t1, const json& t2) {
    std::ostringstream md;
    char buf[512];
    // A published figure outside our interval is marked: the paper gives no per-instruction errors,
    // so that is all the comparison there can be.
    auto outside = [](double paper, const json& ci) { return paper < ci[0].get<double>() || paper > ci[1].get<double>(); };
    const json& any = t1.is_null() ? t2 : t1;
    const std::string moves = any.contains("moves") ? any["moves"].dump() : "its";
    md << "Intervals: [95% percentile bootstrap over the test split's " << moves << " moves, "
       << learn::BootstrapOptions{}.draws << " draws]: a move's 9 instructions are resampled together (they share a board and a gold answer); "
          "with several seeds each draw resamples the moves once and averages the statistic over the seeds. An interval "
          "is of these models on a population of moves like these, not of retraining (the ± sd is that). The paper's "
          "figures come without per-instruction errors, so they can only be set beside ours: † marks a published figure "
          "outside our 95% interval (a descriptive comparison: the interval does not hold the published figure's own "
          "sampling or training noise); unmarked, it lies inside.\n\n";
    if (!t1.is_null()) {
      md << "## Table 1 (test, " << t1["n"] << " instructions; block lengths; ours: " << OursLabel(t1) << " [95% interval])\n\n"
         << "| row | variant | source median (paper / ours) | source mean | target median | target mean | advised |\n"
         << "| --- | --- | --- | --- | --- | --- | --- |\n";
      for (const auto& r : t1["rows"]) {
        std::string cells;
        for (const char* q : {"source", "target"})
          for (const char* k : {"median", "mean"}) {
            char paper[32] = "—";
            const bool ours = !r["ours"].is_null();
            const json& ci = ours ? r["ours"][q][std::string(k) + "_ci95"] : json();
            if (!r["paper"][q][k].is_null())
              std::snprintf(paper, sizeof paper, "%.2f%s", r["paper"][q][k].get<double>(),
                            ours && outside(r["paper"][q][k].get<double>(), ci) ? "†" : "");
            if (!ours) {
              std::snprintf(buf, sizeof buf, " %s / — |", paper);
            } else {
              std::snprintf(buf, sizeof buf, " %s / %.2f%s [%.2f, %.2f] |", paper, r["ours"][q][k].get<double>(),
                            SpreadText(r["ours"][q][std::string(k) + "_sd"]).c_str(), ci[0].get<double>(), ci[1].get<double>());
            }
            cells += buf;
          }
        std::string advised = r.contains("advised") ? std::to_string(static_cast<int>(std::lround(r["advised"].get<double>()))) : "";
        if (r.contains("retries")) advised += " (retries " + std::to_string(static_cast<int>(std::lround(r["retries"].get<double>()))) + ")";
        md << "| " << r["row"].get<std::string>() << " " << r["name"].get<std::string>() << " | " << r["variant"].get<std::string>()
           << " |" << cells << " " << advised << " |\n";
      }
      md << "\n## Paired differences (Table 1's rows minus their reference rows, on the same " << t1["n"] << " instructions)\n\n"
         << "A − B with its 95% interval (the same draws of moves for both rows, seeds averaged within each draw); "
            "* the interval excludes 0 (two-sided p < 0.05 from the draws: 2 min(P(d ≤ 0), P(d ≥ 0))). References: "
            "board-aware against faithful, auto-advised against the paper's advisor, +follow against the network alone, "
            "auto against M2-board (M2 without board rows), the other networks against M2.\n\n"
         << "| row | variant | against | source median | source mean | target median | target mean |\n"
         << "| --- | --- | --- | --- | --- | --- | --- |\n";
      for (const auto& r : t1["rows"]) {
        if (!r.contains("difference")) continue;
        const json& d = r["difference"];
        md << "| " << r["row"].get<std::string>() << " | " << r["variant"].get<std::string>() << " | "
           << d["against"].get<std::string>() << " |" << DifferenceCells(d) << "\n";
      }
    }
    if (t2.is_null()) return md.str();
    md << (t1.is_null() ? "" : "\n")
       << "## Table 2 (test; accuracy of self-generated advice, paper / ours: " << OursLabel(t2) << " [95% interval])\n\n"
       << "| row | variant | source | target |\n| --- | --- | --- | --- |\n";
    for (const auto& r : t2["rows"]) {
      md << "| " << r["row"].get<std::string>() << " " << r["name"].get<std::string>() << " | " << r["variant"].get<std::string>() << " |";
      for (const char* q : {"source", "target"}) {
        const json& ci = r["ours"][std::string(q) + "_ci95"];
        const double paper = r["paper"][q].get<double>();
        std::snprintf(buf, sizeof buf, " %.0f%%%s / %.1f%%%s [%.1f, %.1f] |", 100 * paper, outside(paper, ci) ? "†" : "",
                      100 * r["ours"][q].get<double>(), SpreadText(r["ours"][std::string(q) + "_sd"], 100, 1).c_str(),
                      100 * ci[0].get<double>(), 100 * ci[1].get<double>());
        md << buf;
      }
      md << "\n";
    }
    return md.str();
  }

  TableOptions o_;
  fs::path models_;
  // Table 1's figures, shown only once the test ledger has this run's line (AppendLedgerAndShow),
  // so that a run killed while Table 2 is evaluated has shown nothing the ledger does not hold.
  std::string shown_;
  void AppendLedgerAndShow() {
    AppendTestLedger(ledger_models_, ledger_rows_);
    std::fputs(shown_.c_str(), stdout);
    shown_.clear();
  }
  // What this run read of the test split and showed, for its line in the test ledger.
  std::vector<LedgerModel> ledger_models_;
  json ledger_rows_ = json::array();
  std::mutex fingerprints_mu_;                           // the steps' jobs check them on their threads
  std::map<fs::path, uint32_t> grounding_fingerprints_;  // of the grounding files the pairs read
  std::map<fs::path, std::string> grounding_steps_;      // each grounding file's step in the plan
  WorkPlan plan_{"table", {}, {}};                        // the steps, as the planning pass found them
  std::vector<std::string> table_command_;                // TableCommand(o_), once
  std::atomic<bool> cancel_{false};  // raised when a step fails: the others stop at their next report
  std::vector<std::function<void(learn::CoreShare*)>> jobs_;  // the run pass's job for each plan step
  Splits data_;
  learn::Split test_;
  int step_ = 0;  // steps run so far
  bool planning_ = false;  // TrainAll only counts the steps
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
