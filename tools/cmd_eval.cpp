// `blocks eval`: the paper-shaped table of source/target median and mean errors.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>

#include "blocks/learn/model_io.h"
#include "cli_util.h"
#include "commands.h"

namespace blocks::tools {

namespace {

struct EvalOptions {
  std::vector<std::string> models;
  std::string split = "test";
  std::string data;
  std::string json_file;
  uint64_t seed = 1;  // advice sentence choice
  std::string follow_style = "project";
  double follow_margin = learn::kFollowMargin;  // m
  bool follow_from_centre = false;
};

void RunEval(const EvalOptions& o) {
  const auto dir = ResolveData(o.data);
  const learn::Split split = learn::LoadSplit(dir, o.split);
  nlohmann::json rows = nlohmann::json::array();
  std::printf("%s split, %zu instructions; error in block lengths (0.1524 m)\n", o.split.c_str(), split.examples.size());
  std::printf("%-34s %8s %8s   %8s %8s\n", "", "Source", "", "Target", "");
  std::printf("%-34s %8s %8s   %8s %8s\n", "Model", "Median", "Mean", "Median", "Mean");
  for (const char* id : {"M1", "M2", "M4", "M5"}) {
    const auto r = FindPaperRow(id);
    std::printf("%-34s %8.2f %8.2f   %8.2f %8.2f\n", (std::string(r->id) + " (paper, test)").c_str(), r->source_median,
                r->source_mean, r->target_median, r->target_mean);
  }
  std::map<std::string, std::vector<PairScore>> by_name;  // seeds of one model, for mean +- sd
  std::vector<std::string> names;
  for (const auto& m : o.models) {
    const ModelPair pair = LoadModelPair(m);
    const AdviceContext advice = LoadAdvice(pair);
    if (advice.setup) {
      // Advice models: the protocol a person follows (advice only where the unadvised prediction is
      // in the wrong quadrant), and advice always given.
      // With a restrictive grounding model (M5), also the agent that follows its advice
      // (learn::FollowRestrictiveAdvice), as a separate "+follow" row: the network is the same, and
      // one evaluation gives both rows.
      const learn::GroundingModel* grounding = advice.setup->grounding();
      learn::FollowOptions fo;
      fo.style = o.follow_style == "condition" ? learn::FollowStyle::kCondition : learn::FollowStyle::kProject;
      fo.margin = o.follow_margin;
      fo.from_board_centre = o.follow_from_centre;
      using SourceTarget = std::pair<learn::AdviceEvalResult, learn::AdviceEvalResult>;
      std::vector<std::pair<learn::AdviceMode, SourceTarget>> by_mode;
      for (const auto mode : {learn::AdviceMode::kWhenWrong, learn::AdviceMode::kAlways})
        by_mode.emplace_back(mode, SourceTarget{learn::EvaluateWithAdvice(pair.source, *advice.setup, split, mode, o.seed, grounding, fo),
                                                learn::EvaluateWithAdvice(pair.target, *advice.setup, split, mode, o.seed + 1, grounding, fo)});
      for (const bool follow : {false, true}) {
        if (follow && grounding == nullptr) continue;
        for (const auto& [mode, st] : by_mode) {
          const auto& [rs, rt] = st;
          // The row's view of one evaluation: with or without following.
          const learn::ErrorSummary& es = follow ? rs.error : rs.network;
          const learn::ErrorSummary& et = follow ? rt.error : rt.network;
          auto inside = [&](const learn::AdviceEvalResult& r) { return follow ? r.inside_rate() : r.inside_network_rate(); };
          int any = 0;
          for (size_t i = 0; i < rs.advised_mask.size(); ++i) any += rs.advised_mask[i] || rt.advised_mask[i];
          const bool always = mode == learn::AdviceMode::kAlways;
          const std::string name =
              pair.source.name + (follow ? std::string("+follow") + (o.follow_style == "condition" ? "-cond" : "") +
                                                (o.follow_from_centre ? "-from-centre" : "")
                                         : "");
          const std::string label = name + (always ? " always" : "") + " (" +
                                    std::filesystem::path(m).filename().string() + ")";
          std::printf("%-34s %8.2f %8.2f   %8.2f %8.2f   advised %d src / %d tgt / %d any; inside %.1f%% / %.1f%%\n",
                      label.c_str(), es.median, es.mean, et.median, et.mean, rs.advised, rt.advised, any,
                      100 * inside(rs), 100 * inside(rt));
          if (!always) {
            if (!follow)
              std::printf("%-34s %8.2f %8.2f   %8.2f %8.2f\n", ("  (" + pair.source.name + " before advice)").c_str(),
                          rs.without.median, rs.without.mean, rt.without.median, rt.without.mean);
            PairScore sc{es, et};
            if (by_name[name].empty()) names.push_back(name);
            by_name[name].push_back(sc);
          }
          auto side = [&](const learn::AdviceEvalResult& r, const learn::ErrorSummary& e, int epoch) {
            return nlohmann::json{{"median", e.median},
                                  {"mean", e.mean},
                                  {"advised", r.advised},
                                  {"inside_advised_quadrant", inside(r)},
                                  {"inside_advised_quadrant_network", r.inside_network_rate()},
                                  {"moved_by_following", follow ? r.followed_moved : 0},
                                  {"epoch", epoch},
                                  {"before_advice", {{"median", r.without.median}, {"mean", r.without.mean}}}};
          };
          rows.push_back({{"model", name + (always ? "-always" : "")},
                          {"dir", m},
                          {"mode", always ? "always" : "when-wrong"},
                          {"follow", follow},
                          {"advised", any},
                          {"source", side(rs, es, pair.source.epoch)},
                          {"target", side(rt, et, pair.target.epoch)}});
        }
      }
      continue;
    }
    const PairScore s = ScorePair(pair, split);
    if (by_name[pair.source.name].empty()) names.push_back(pair.source.name);
    by_name[pair.source.name].push_back(s);
    const std::string label = pair.source.name + " (" + std::filesystem::path(m).filename().string() + ")";
    std::printf("%-34s %8.2f %8.2f   %8.2f %8.2f\n", label.c_str(), s.source.median, s.source.mean, s.target.median,
                s.target.mean);
    rows.push_back({{"model", pair.source.name},
                    {"dir", m},
                    {"source", {{"median", s.source.median}, {"mean", s.source.mean}, {"epoch", pair.source.epoch}}},
                    {"target", {{"median", s.target.median}, {"mean", s.target.mean}, {"epoch", pair.target.epoch}}}});
  }
  nlohmann::json aggregates = nlohmann::json::array();
  for (const auto& name : names) {
    const auto& v = by_name[name];
    if (v.size() < 2) continue;
    auto stat = [&](auto get) {
      double mean = 0, sq = 0;
      for (const auto& s : v) mean += get(s);
      mean /= static_cast<double>(v.size());
      for (const auto& s : v) sq += (get(s) - mean) * (get(s) - mean);
      return std::pair<double, double>(mean, std::sqrt(sq / static_cast<double>(v.size() - 1)));  // sample sd
    };
    const auto sm = stat([](const PairScore& s) { return s.source.median; });
    const auto sa = stat([](const PairScore& s) { return s.source.mean; });
    const auto tm = stat([](const PairScore& s) { return s.target.median; });
    const auto ta = stat([](const PairScore& s) { return s.target.mean; });
    const std::string label = name + " (" + std::to_string(v.size()) + " seeds, mean+-sd)";
    std::printf("%-34s %4.2f+-%.2f %4.2f+-%.2f   %4.2f+-%.2f %4.2f+-%.2f\n", label.c_str(), sm.first, sm.second, sa.first,
                sa.second, tm.first, tm.second, ta.first, ta.second);
    aggregates.push_back({{"model", name}, {"seeds", v.size()},
                          {"source", {{"median", {{"mean", sm.first}, {"sd", sm.second}}}, {"mean", {{"mean", sa.first}, {"sd", sa.second}}}}},
                          {"target", {{"median", {{"mean", tm.first}, {"sd", tm.second}}}, {"mean", {{"mean", ta.first}, {"sd", ta.second}}}}}});
  }
  if (!o.json_file.empty()) {
    const nlohmann::json j = {{"split", o.split}, {"n", split.examples.size()}, {"rows", rows}, {"aggregates", aggregates}};
    learn::WriteFileAtomic(o.json_file, j.dump(2) + "\n");
  }
}

}  // namespace

void RegisterEval(CLI::App* app) {
  auto* eval = app->add_subcommand("eval", "Evaluate trained models on a split");
  auto o = std::make_shared<EvalOptions>();
  eval->add_option("--models", o->models, "Model directories (each with source.blkm and target.blkm)")->required();
  eval->add_option("--split", o->split, "dev or test")->check(CLI::IsMember({"dev", "test"}));
  eval->add_option("--data", o->data, "Data directory");
  eval->add_option("--json", o->json_file, "Write the rows as JSON to this file");
  eval->add_option("--seed", o->seed, "Seed of the advice paraphrase choice");
  eval->add_option("--follow-style", o->follow_style,
                   "project: move the advised prediction to the nearest point inside the region; condition: "
                   "first restrict the network's reference-block distribution to votes inside it")
      ->check(CLI::IsMember({"project", "condition"}));
  eval->add_option("--follow-margin", o->follow_margin,
                   "How far inside the advised region (m) a followed prediction must lie")
      ->check(CLI::Range(0.0, learn::kBoardHalf));
  eval->add_flag("--follow-from-centre", o->follow_from_centre,
                 "Ablation: +follow rows follow from the board centre instead of the network's advised point");
  eval->callback([o] {
    if (o->follow_from_centre && o->follow_style == "condition")
      throw std::invalid_argument("--follow-from-centre ablates --follow-style project (conditioning reads no advised point)");
    RunEval(*o);
  });
}

}  // namespace blocks::tools
