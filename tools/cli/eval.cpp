// `blocks eval`: the paper-shaped table of source/target median and mean errors.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>

#include "blocks/agent/evaluate.h"
#include "blocks/agent/predictions.h"
#include "blocks/learn/model_io.h"
#include "common/util.h"
#include "experiments/paper_rows.h"
#include "cli/commands.h"
#include "experiments/error_rows.h"
#include "experiments/seed_stats.h"
#include "experiments/test_ledger.h"

namespace blocks::tools {

namespace fs = std::filesystem;

namespace {

struct PairScore {
  learn::ErrorSummary source;
  learn::ErrorSummary target;
  std::vector<double> source_errors, target_errors;  // per instruction (the seeds' interval)
};

struct EvalOptions {
  std::vector<std::string> models;
  std::string split = "test";
  std::string data;
  std::string json_file;
  uint64_t seed = 1;  // advice sentence choice
  std::string follow_style = "project";
  double follow_margin = learn::kFollowMargin;  // m
  bool follow_from_centre = false;
  std::string protocol;  // "" = the models' own person (DefaultProtocol)
  std::string regions;   // region classifiers for M7, M8
  std::string advisor;   // a no-person pair advising M7-M9
  std::string predictions_out;  // the pair's predictions as a `blocks score` file
  bool allow_unfinished = false;
};

// The points a pair's plans give, as `blocks score` reads them: the final point of each coordinate,
// and where the move grasps when that is not the source point.
void WritePredictions(const std::string& file, const std::string& split, const std::vector<agent::CoordinatePlan>& source,
                      const std::vector<agent::CoordinatePlan>& target) {
  std::string all;
  for (size_t i = 0; i < source.size(); ++i) {
    const Eigen::Vector3d& grasp = source[i].GraspPoint();
    all += agent::PredictionLine(split, static_cast<int>(i), source[i].point(), target[i].point(),
                                 grasp == source[i].point() ? std::nullopt : std::optional<Eigen::Vector3d>(grasp));
  }
  learn::WriteFileAtomic(file, all);
  std::printf("wrote %zu predictions to %s\n", source.size(), file.c_str());
}

void RunEval(const EvalOptions& o) {
  const auto dir = ResolveData(o.data);
  const learn::Split split = learn::LoadSplit(dir, o.split);
  const learn::Clusters clusters = learn::MoveClusters(split);
  nlohmann::json rows = nlohmann::json::array();
  nlohmann::json ledger_rows = nlohmann::json::array();
  std::vector<LedgerModel> ledger_models;
  std::string shown;                        // the rows, shown after the ledger's line
  std::function<void()> write_predictions;  // --predictions-out, written after it too
  std::printf("%s split, %zu instructions in %zu moves; error in block lengths (0.1524 m); [95%% interval, resampling moves]\n",
              o.split.c_str(), split.examples.size(), clusters.size());
  std::printf("%s", ErrorTableHeader().c_str());
  for (const char* id : {"M1", "M2", "M4", "M5", "auto"}) std::printf("%s\n", FormatPaperErrorRow(*FindPaperRow(id)).c_str());
  std::map<std::string, std::vector<PairScore>> by_name;  // seeds of one model, for mean +- sd
  std::vector<std::string> names;
  agent::FollowSettings follow;
  follow.options.style = o.follow_style == "condition" ? learn::FollowStyle::kCondition : learn::FollowStyle::kProject;
  follow.options.margin = o.follow_margin;
  follow.options.from_board_centre = o.follow_from_centre;
  for (const auto& m : o.models) {
    agent::LoadOptions lo;
    lo.regions_dir = o.regions;
    lo.advisor_dir = o.advisor;
    lo.allow_unfinished = o.allow_unfinished;
    const agent::ModelSet pair = agent::ModelSet::Load(m, lo);
    WarnIfUnfinished(pair);
    ledger_models.push_back({m, pair.Fingerprint()});
    const std::string& model_name = pair.name();
    // A protocol is how advice reaches an advice model; given for a pair that takes none, it would be ignored.
    if (!pair.TakesAdvice() && !o.protocol.empty())
      throw std::invalid_argument(m + ": --protocol " + o.protocol + " needs models trained for advice (" + model_name +
                                  " takes none; to self-generate advice for an advice model, give this pair as --advisor)");
    if (pair.TakesAdvice()) {
      // Advice models: the protocol a person follows (advice only where the unadvised prediction is
      // in the wrong quadrant), and advice always given.
      // With a restrictive grounding model (M5), also the agent that follows its advice
      // (learn::FollowRestrictiveAdvice), as a separate "+follow" row: the network is the same, and
      // one evaluation gives both rows.
      const agent::Protocol protocol = o.protocol.empty() ? agent::DefaultProtocol(pair.advice()) : agent::ParseProtocol(o.protocol);
      if (!agent::ProtocolFits(protocol, pair.advice()))
        throw std::invalid_argument(m + ": --protocol " + o.protocol + " needs models trained for it (these: " +
                                    learn::AdviceProtocolName(pair.advice()) + ")");
      const bool can_follow = protocol == agent::Protocol::kCorrective ? pair.corrective() != nullptr : pair.restrictive() != nullptr;
      // The network's rows and the +follow rows are separate runs, as `table` runs them: where the
      // person looks again (M7's retry), what they see depends on whether the agent followed.
      // agent::EvaluatePair: the one way a pair is run, with one seeding rule (--seed s: the
      // person's sentences seeded 2s - 1 and 2s).
      std::map<std::pair<bool, agent::AdviceMode>, agent::PairEval> runs;
      for (const bool with_follow : {false, true}) {
        if (with_follow && !can_follow) continue;
        for (const auto mode : {agent::AdviceMode::kWhenWrong, agent::AdviceMode::kAlways}) {
          agent::PairRun run;
          run.protocol = protocol;
          run.mode = mode;
          run.follow = follow;
          run.follow.enabled = with_follow;
          run.seed = o.seed;
          runs[{with_follow, mode}] = agent::EvaluatePair(pair, split, run);
        }
      }
      if (!o.predictions_out.empty()) {
        // Advice when wrong, followed where the protocol follows.
        const agent::PairEval& e = runs.at({can_follow, agent::AdviceMode::kWhenWrong});
        write_predictions = [&o, s = e.source.plans, t = e.target.plans] { WritePredictions(o.predictions_out, o.split, s, t); };
      }
      for (const bool with_follow : {false, true}) {
        if (with_follow && !can_follow) continue;
        for (const auto mode : {agent::AdviceMode::kWhenWrong, agent::AdviceMode::kAlways}) {
          const agent::PairEval& ev = runs.at({with_follow, mode});
          const agent::CoordinateEval& rs = ev.source;
          const agent::CoordinateEval& rt = ev.target;
          // The row's view of one evaluation: with or without following.
          const learn::ErrorSummary& es = with_follow ? rs.error : rs.network;
          const learn::ErrorSummary& et = with_follow ? rt.error : rt.network;
          const std::vector<double>& errors_s = with_follow ? rs.errors : rs.network_errors;
          const std::vector<double>& errors_t = with_follow ? rt.errors : rt.network_errors;
          auto inside = [&](const agent::CoordinateEval& r) { return with_follow ? r.inside_rate() : r.inside_network_rate(); };
          const int any = ev.advised;
          const bool always = mode == agent::AdviceMode::kAlways;
          const std::string name =
              model_name + (with_follow ? std::string("+follow") + (o.follow_style == "condition" ? "-cond" : "") +
                                              (o.follow_from_centre ? "-from-centre" : "")
                                        : "");
          const std::string label = name + (always ? " always" : "") + " (" +
                                    std::filesystem::path(m).filename().string() + ")";
          const ErrorRow row = MakeErrorRow(label, {errors_s}, {errors_t}, clusters);
          // Corrective advice (M6) names no region: no share inside one ("-", JSON null).
          auto inside_text = [&](const agent::CoordinateEval& r) {
            char b[32];
            if (r.with_region == 0) return std::string("\u2013");
            std::snprintf(b, sizeof b, "%.1f%%", 100 * inside(r));
            return std::string(b);
          };
          shown += StrPrintf("%s   advised %d src / %d tgt / %d any; inside %s / %s\n", FormatErrorRow(row).c_str(), rs.advised,
                             rt.advised, any, inside_text(rs).c_str(), inside_text(rt).c_str());
          ledger_rows.push_back(LedgerRow(label, es, et));
          const ErrorRow before = MakeErrorRow("  (" + model_name + " before advice)", {rs.without_errors}, {rt.without_errors}, clusters);
          if (!always) {
            if (!with_follow) {
              shown += FormatErrorRow(before) + "\n";
              ledger_rows.push_back(LedgerRow(before.label, rs.without, rt.without));
            }
            PairScore sc{es, et, errors_s, errors_t};
            if (by_name[name].empty()) names.push_back(name);
            by_name[name].push_back(sc);
          }
          auto side = [&](const agent::CoordinateEval& r, const ErrorSide& e, const ErrorSide& b, int epoch) {
            nlohmann::json j = ErrorSideJson(e);
            j.update({{"advised", r.advised},
                      {"inside_advised_quadrant", r.with_region == 0 ? nlohmann::json(nullptr) : nlohmann::json(inside(r))},
                      {"inside_advised_quadrant_network",
                       r.with_region == 0 ? nlohmann::json(nullptr) : nlohmann::json(r.inside_network_rate())},
                      {"moved_by_following", with_follow ? r.followed_moved : 0},
                      {"unfollowable", r.unfollowable},
                      {"epoch", epoch},
                      {"before_advice", {{"median", r.without.median},
                                         {"mean", r.without.mean},
                                         {"median_ci95", IntervalJson(b.estimate.median_ci)},
                                         {"mean_ci95", IntervalJson(b.estimate.mean_ci)}}}});
            return j;
          };
          rows.push_back({{"model", name + (always ? "-always" : "")},
                          {"dir", m},
                          {"mode", always ? "always" : "when-wrong"},
                          {"follow", with_follow},
                          {"advised", any},
                          {"source", side(rs, row.source, before.source, pair.model(learn::Quantity::kSource).epoch)},
                          {"target", side(rt, row.target, before.target, pair.model(learn::Quantity::kTarget).epoch)}});
        }
      }
      continue;
    }
    const auto t0 = std::chrono::steady_clock::now();
    const agent::CoordinateEval source = agent::EvaluateCoordinate(pair.Coordinate(learn::Quantity::kSource), split, nullptr, follow);
    const agent::CoordinateEval target = agent::EvaluateCoordinate(pair.Coordinate(learn::Quantity::kTarget), split, nullptr, follow);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    shown += StrPrintf("(%s: %zu instructions predicted, source and target, in %.3f s)\n", m.c_str(), split.examples.size(), seconds);
    if (!o.predictions_out.empty())
      write_predictions = [&o, s = source.plans, t = target.plans] { WritePredictions(o.predictions_out, o.split, s, t); };
    const PairScore s{source.error, target.error, source.errors, target.errors};
    if (by_name[model_name].empty()) names.push_back(model_name);
    by_name[model_name].push_back(s);
    const std::string label = model_name + " (" + std::filesystem::path(m).filename().string() + ")";
    const ErrorRow row = MakeErrorRow(label, {s.source_errors}, {s.target_errors}, clusters);
    shown += FormatErrorRow(row) + "\n";
    ledger_rows.push_back(LedgerRow(label, s.source, s.target));
    nlohmann::json side_s = ErrorSideJson(row.source), side_t = ErrorSideJson(row.target);
    side_s["epoch"] = pair.model(learn::Quantity::kSource).epoch;
    side_t["epoch"] = pair.model(learn::Quantity::kTarget).epoch;
    rows.push_back({{"model", model_name}, {"dir", m}, {"source", side_s}, {"target", side_t}});
  }
  nlohmann::json aggregates = nlohmann::json::array();
  for (const auto& name : names) {
    const auto& v = by_name[name];
    if (v.size() < 2) continue;
    auto stat = [&](auto get) {
      std::vector<double> seeds;
      for (const auto& s : v) seeds.push_back(get(s));
      return SeedMeanSd(seeds);
    };
    const MeanSd sm = stat([](const PairScore& s) { return s.source.median; });
    const MeanSd sa = stat([](const PairScore& s) { return s.source.mean; });
    const MeanSd tm = stat([](const PairScore& s) { return s.target.median; });
    const MeanSd ta = stat([](const PairScore& s) { return s.target.mean; });
    // The seeds' interval: each draw resamples moves once and averages the statistic over the seeds.
    std::vector<std::vector<double>> source_by_seed, target_by_seed;
    for (const auto& s : v) {
      source_by_seed.push_back(s.source_errors);
      target_by_seed.push_back(s.target_errors);
    }
    const std::string label = name + " (" + std::to_string(v.size()) + " seeds, mean+-sd)";
    const ErrorRow row = MakeErrorRow(label, source_by_seed, target_by_seed, clusters);
    const double sd[4] = {sm.sd, sa.sd, tm.sd, ta.sd};
    shown += FormatErrorRow(row, sd) + "\n";
    const ErrorRow& r = row;
    auto figure = [](const MeanSd& ms, const learn::Interval& ci) {
      return nlohmann::json{{"mean", ms.mean}, {"sd", ms.sd}, {"ci95", IntervalJson(ci)}};
    };
    aggregates.push_back({{"model", name}, {"seeds", v.size()},
                          {"source", {{"median", figure(sm, r.source.estimate.median_ci)}, {"mean", figure(sa, r.source.estimate.mean_ci)}}},
                          {"target", {{"median", figure(tm, r.target.estimate.median_ci)}, {"mean", figure(ta, r.target.estimate.mean_ci)}}}});
  }
  // A test read goes on the ledger before any of its figures is shown or written, so that a run
  // killed before has shown none the ledger does not count.
  if (o.split == "test") AppendTestLedger(ledger_models, ledger_rows);
  std::fputs(shown.c_str(), stdout);
  std::fflush(stdout);
  if (write_predictions) write_predictions();
  if (!o.json_file.empty()) {
    nlohmann::json j = ErrorFileJson(split);
    j.update({{"split", o.split}, {"n", split.examples.size()}, {"rows", rows}, {"aggregates", aggregates}});
    learn::WriteFileAtomic(o.json_file, j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  }
}

}  // namespace

void RegisterEval(CLI::App* app) {
  auto* eval = app->add_subcommand("eval", "Evaluate trained models on a split");
  auto o = std::make_shared<EvalOptions>();
  eval->add_option("--models", o->models, "Model directories (each with source.blkm and target.blkm)")->required();
  eval->add_option("--split", o->split, "dev or test")->check(CLI::IsMember({"dev", "test"}));
  eval->add_option("--data", o->data, "Data directory");
  AddAllowUnfinished(eval, &o->allow_unfinished);
  eval->add_option("--json", o->json_file, "Write the rows as JSON to this file");
  eval->add_option("--seed", o->seed, "Seed of the advice paraphrase choice (the person's sentences seeded 2s-1 and 2s, as every command seeds a run; `table` runs seed 1)")
      ->check(CLI::Range(uint64_t{1}, uint64_t{1} << 62));
  eval->add_option("--follow-style", o->follow_style,
                   "project: move the advised prediction to the nearest point inside the region; condition: "
                   "first restrict the network's reference-block distribution to votes inside it")
      ->check(CLI::IsMember({"project", "condition"}));
  eval->add_option("--follow-margin", o->follow_margin,
                   "How far inside the advised region (m) a followed prediction must lie")
      ->check(FiniteRange(0.0, learn::kBoardHalf));
  eval->add_option("--protocol", o->protocol,
                   "Advice protocol (default: the models' own person: M5 for M4/M5 models, M6 for M6): M5, M6, M7, M8 or M9")
      ->check(CLI::IsMember(std::vector<std::string>(agent::ProtocolNames().begin() + 1, agent::ProtocolNames().end())));
  eval->add_option("--regions", o->regions, "M7, M8: directory of the region classifiers");
  eval->add_option("--advisor", o->advisor, "M7-M9: a pair that takes no advice (e.g. `train auto`) self-generates the advice: its quadrant mass ranks the quadrants (M7, M8) and its prediction centres the square (M9), in place of the region classifiers and the network's own prediction");
  eval->add_option("--predictions-out", o->predictions_out,
                   "Write the pair's predictions (advice models: advice when wrong, followed where the protocol follows) "
                   "as a `blocks score` file (JSON Lines); one --models directory");
  eval->add_flag("--follow-from-centre", o->follow_from_centre,
                 "Ablation: +follow rows follow from the board centre instead of the network's advised point");
  eval->callback([o] {
    if (o->follow_from_centre && o->follow_style == "condition")
      throw std::invalid_argument("--follow-from-centre ablates --follow-style project (conditioning reads no advised point)");
    if (!o->predictions_out.empty() && !o->json_file.empty() &&
        fs::weakly_canonical(o->predictions_out) == fs::weakly_canonical(o->json_file))
      throw std::invalid_argument("--predictions-out and --json name one file (" + o->json_file + "): give two");
    if (!o->predictions_out.empty() && fs::is_directory(o->predictions_out))
      throw std::invalid_argument("--predictions-out " + o->predictions_out + " is a directory; give a file name");
    if (!o->predictions_out.empty() && o->models.size() != 1)
      throw std::invalid_argument("--predictions-out writes one pair's predictions: give one --models directory (" +
                                  std::to_string(o->models.size()) + " given)");
    agent::RefuseRepeatedModelFolders(o->models, "--models");
    RunEval(*o);
  });
}

}  // namespace blocks::tools
