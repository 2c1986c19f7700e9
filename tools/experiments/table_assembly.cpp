#include "experiments/table_assembly.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <utility>

#include <nlohmann/json.hpp>

#include "blocks/agent/evaluate.h"
#include "blocks/agent/models.h"
#include "blocks/agent/protocol.h"
#include "blocks/learn/bootstrap.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "common/progress.h"
#include "common/util.h"
#include "experiments/error_rows.h"
#include "experiments/paper_rows.h"
#include "experiments/seed_stats.h"
#include "experiments/test_ledger.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using learn::Quantity;
using nlohmann::json;

namespace {

// A spread over seeds as JSON: null for one seed, which has none (0 would read as "no spread").
json SdJson(double sd, size_t seeds) { return seeds > 1 ? json(sd) : json(nullptr); }
// " ± SD" for the tables, or nothing for one seed.
std::string SpreadText(const json& sd, double scale = 1.0, int digits = 2) {
  if (sd.is_null()) return "";
  char buf[48];
  std::snprintf(buf, sizeof buf, " ± %.*f", digits, scale * sd.get<double>());
  return buf;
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

// Tables 1 and 2 of a table folder: the selected rows, each evaluated over the seeds on test, and
// the files and text they are written as.
class TableAssembly {
 public:
  TableAssembly(const TableOptions& o, fs::path models, const learn::Split& test) : o_(o), models_(std::move(models)), test_(test) {}

  // Writes the tables (a whole table's files, or the selected rows' own) and prints them.
  void Write(double trained, std::chrono::steady_clock::time_point start) {
    if (!o_.rows.empty()) {
      // Some rows only: their own files, so a whole table in the same folder is not overwritten.
      const json t1 = Rows().empty() ? json(nullptr) : Table1();
      const json t2 = Table2Selected() ? Table2() : json(nullptr);
      AppendLedgerAndShow();
      const std::string md = Markdown(t1, t2);
      std::string wrote;
      if (!t1.is_null()) {
        learn::WriteFileAtomic(o_.out / "table1_rows.json", t1.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
        wrote += "table1_rows.json, ";
      }
      if (!t2.is_null()) {
        learn::WriteFileAtomic(o_.out / "table2_rows.json", t2.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
        wrote += "table2_rows.json, ";
      }
      learn::WriteFileAtomic(o_.out / "tables_rows.md", md);
      std::printf("\n%s\nwrote %s/%stables_rows.md (%s training, %s in all)\n", md.c_str(), o_.out.c_str(), wrote.c_str(),
                  FormatDuration(trained).c_str(), FormatDuration(Since(start)).c_str());
      return;
    }
    const json t1 = Table1();
    const json t2 = Table2();
    AppendLedgerAndShow();
    learn::WriteFileAtomic(o_.out / "table1.json", t1.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
    learn::WriteFileAtomic(o_.out / "table2.json", t2.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
    const std::string md = Markdown(t1, t2);
    learn::WriteFileAtomic(o_.out / "tables.md", md);
    std::printf("\n%s\nwrote %s/table1.json, table2.json, tables.md (%s training, %s in all)\n", md.c_str(), o_.out.c_str(),
                FormatDuration(trained).c_str(), FormatDuration(Since(start)).c_str());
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
        const MeanSd med = SeedMeanSd(v[std::string(q) + ".median"]), mean = SeedMeanSd(v[std::string(q) + ".mean"]);
        const learn::ErrorEstimate& e = estimates[r * 2 + (std::string(q) == "source" ? 0 : 1)];
        ours[q] = {{"median", med.mean}, {"mean", mean.mean}, {"median_sd", SdJson(med.sd, seeds)}, {"mean_sd", SdJson(mean.sd, seeds)},
                   {"median_ci95", IntervalJson(e.median_ci)}, {"mean_ci95", IntervalJson(e.mean_ci)},
                   {"per_seed", {{"median", v[std::string(q) + ".median"]}, {"mean", v[std::string(q) + ".mean"]}}}};
      }
      json row = {{"row", spec.row}, {"variant", spec.variant}, {"name", RowName(spec.row)}, {"paper", PaperJson(spec.row)},
                  {"ours", ours}, {"advised", SeedMeanSd(advised).mean}, {"seeds", o_.seeds}};
      if (spec.protocol == agent::Protocol::kRetry) row["retries"] = SeedMeanSd(retries).mean;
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
                          ours["target"]["median"].get<double>(), ours["target"]["mean"].get<double>(), SeedMeanSd(advised).mean,
                          reads, reads == 1 ? "" : "s");
      ledger_rows_.push_back(LedgerRow(std::string(spec.row) + " " + spec.variant,
                                       {.mean = SeedMeanSd(v["source.mean"]).mean, .median = SeedMeanSd(v["source.median"]).mean},
                                       {.mean = SeedMeanSd(v["target.mean"]).mean, .median = SeedMeanSd(v["target.median"]).mean}));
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
        const MeanSd s = SeedMeanSd(of("source")), t = SeedMeanSd(of("target"));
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
    const std::string moves = any.contains("moves") ? any["moves"].dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) : "its";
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
 private:
  static double Since(std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  }
  fs::path Dir(const std::string& family, int seed) const { return models_ / (family + "-seed" + std::to_string(seed)); }

  TableOptions o_;
  fs::path models_;
  const learn::Split& test_;  // empty where the rows are only listed (TableNeeds)
};

}  // namespace

bool TableNeeds(const TableOptions& options, const std::string& family) {
  static const learn::Split kNoTest;
  return TableAssembly(options, {}, kNoTest).Needs(family);
}

void AssembleTables(const TableOptions& options, const fs::path& models, const learn::Split& test, double trained_seconds,
                    std::chrono::steady_clock::time_point start) {
  TableAssembly(options, models, test).Write(trained_seconds, start);
}

}  // namespace blocks::tools
