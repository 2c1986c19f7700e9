#include "episode.h"

#include <algorithm>

#include "blocks/learn/model_io.h"
#include "blocks/sim/placement.h"
#include "blocks/sim/render_scene.h"
#include "blocks/sim/simulator.h"
#include "convert.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

AdvisedPrediction PredictWithAdvice(const learn::BaselinePredictor& predictor, const learn::AdviceSetup& setup,
                                    const learn::World& world, const std::string& instruction,
                                    const std::string& advice, const learn::GroundingModel* follow) {
  AdvisedPrediction r;
  r.network = predictor.Predict(world, instruction, [&](learn::BaselineBatch<float>* b, size_t) {
    setup.AddSentences(predictor.model().vocabulary, {advice}, b);
  });
  r.point = r.network;
  if (follow != nullptr && follow->config.kind == learn::GroundingKind::kRestrictive) {
    const learn::FollowResult f = learn::FollowRestrictiveAdvice(*follow, advice, r.network);
    if (!f.understood) throw std::invalid_argument("advice \"" + advice + "\" not understood: " + f.reason);
    r.point = f.point;
    r.moved = f.moved;
  }
  return r;
}

std::optional<Eigen::Vector3d> StablePlacementInAdvice(const sim::Simulator& simulator, int moving_block,
                                                     const Eigen::Vector3d& target, const learn::GroundingModel& grounding,
                                                     const std::string& advice) {
  sim::PlacementQuery q;
  q.moving_block = moving_block;
  q.near = ToSim(target);
  std::vector<Eigen::Vector3d> candidates;
  for (const sim::Vec3& c : sim::StablePlacements(simulator.model(), simulator.State(), q)) candidates.push_back(FromSim(c));
  const learn::RegionCheck check = learn::CheckInsideWithMargin(grounding, advice, candidates, learn::kBlockInsideMargin);
  const auto it = std::find(check.accepted.begin(), check.accepted.end(), true);
  if (it == check.accepted.end()) return std::nullopt;
  return candidates[static_cast<size_t>(it - check.accepted.begin())];
}

bool AdviceIsAboutSource(const std::string& advice) {
  const auto t = learn::Tokenize(advice);
  auto has = [&](const char* w) { return std::find(t.begin(), t.end(), w) != t.end(); };
  return !has("target") && (has("block") || has("source"));
}

namespace {

std::array<double, 3> Arr(const Eigen::Vector3d& p) { return {p.x(), p.y(), p.z()}; }
std::string Fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

// The region the grounding model reads from the advice: grid cells it classifies as inside.
void AddGroundedRegion(const learn::GroundingModel& g, const std::string& advice, render::Scene* scene) {
  const int n = 16;
  const double cell = 2 * learn::kBoardHalf / n;
  std::vector<Eigen::Vector3d> centres;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      centres.emplace_back(-learn::kBoardHalf + (i + 0.5) * cell, 0.0762, -learn::kBoardHalf + (j + 0.5) * cell);
  const learn::GroundResults grounded = learn::Ground(g, advice, centres);
  for (size_t k = 0; k < grounded.inside_probability.size(); ++k) {
    if (grounded.inside_probability[k] <= 0.5) continue;
    render::Region r;
    r.x_min = centres[k].x() - cell / 2;
    r.x_max = centres[k].x() + cell / 2;
    r.z_min = centres[k].z() - cell / 2;
    r.z_max = centres[k].z() + cell / 2;
    scene->regions.push_back(r);
  }
}

}  // namespace

render::Scene EpisodeScene(const sim::WorldModel& world_model, const sim::WorldState& state, int highlighted,
                           const Eigen::Vector3d& source, const Eigen::Vector3d& target,
                           const std::optional<Eigen::Vector3d>& gold_source,
                           const std::optional<Eigen::Vector3d>& gold_target, const learn::GroundingModel* grounding,
                           const std::string& advice, const std::vector<std::string>& caption) {
  render::Scene sc;
  sim::FillRenderScene(world_model, state, highlighted, &sc);
  sc.markers.push_back({render::MarkerShape::kCross, Arr(source), {0.05f, 0.05f, 0.05f}, 0.12});
  sc.markers.push_back({render::MarkerShape::kCircle, Arr(target), {0.05f, 0.05f, 0.05f}, 0.14});
  if (gold_source) sc.markers.push_back({render::MarkerShape::kSquare, Arr(*gold_source), {0.1f, 0.6f, 0.1f}, 0.17});
  if (gold_target) sc.markers.push_back({render::MarkerShape::kSquare, Arr(*gold_target), {0.85f, 0.1f, 0.1f}, 0.17});
  if (!advice.empty() && grounding != nullptr) AddGroundedRegion(*grounding, advice, &sc);
  sc.caption = caption;
  return sc;
}

EpisodeOutput RunEpisode(const ModelPair& models, const AdviceContext& advice, const EpisodeInput& in,
                         render::Renderer* renderer, const render::RenderOptions& options, const fs::path& out_dir) {
  if (in.instruction.find_first_not_of(" \t\r\n") == std::string::npos)
    throw std::invalid_argument("empty instruction");
  const learn::BaselinePredictor ps(models.source, InteractiveThreads()), pt(models.target, InteractiveThreads());
  Eigen::Vector3d src = ps.Predict(in.world, in.instruction);
  Eigen::Vector3d tgt = pt.Predict(in.world, in.instruction);
  json rec;
  rec["name"] = in.name;
  rec["instruction"] = in.instruction;
  rec["models"] = models.dir.string();
  rec["prediction_without_advice"] = {{"source", JsonPoint(src)}, {"target", JsonPoint(tgt)}};
  bool about_source = false, followed = false;
  if (!in.advice.empty()) {
    if (!advice.setup) throw std::invalid_argument(models.dir.string() + ": these models take no advice (train advice --protocol M5)");
    about_source = AdviceIsAboutSource(in.advice);
    if (advice.grounding) {
      const auto g = learn::Ground(*advice.grounding, in.advice, about_source ? src : tgt);
      if (!g.understood) throw std::invalid_argument("advice \"" + in.advice + "\" not understood: " + g.reason);
    }
    const AdvisedPrediction a = PredictWithAdvice(about_source ? ps : pt, *advice.setup, in.world, in.instruction,
                                                  in.advice, in.follow ? advice.grounding.get() : nullptr);
    (about_source ? src : tgt) = a.point;
    followed = in.follow && advice.grounding != nullptr;
    rec["advice"] = {{"text", in.advice},
                     {"applies_to", about_source ? "source" : "target"},
                     {"network_prediction", JsonPoint(a.network)},
                     {"followed", followed},
                     {"moved_into_region", a.moved}};
  }
  rec["prediction"] = {{"source", JsonPoint(src)}, {"target", JsonPoint(tgt)}};
  if (in.gold_source) rec["gold"]["source"] = JsonPoint(*in.gold_source);
  if (in.gold_target) rec["gold"]["target"] = JsonPoint(*in.gold_target);
  if (in.gold_source) rec["model_error"]["source"] = learn::BlockDistance(src, *in.gold_source);
  if (in.gold_target) rec["model_error"]["target"] = learn::BlockDistance(tgt, *in.gold_target);

  sim::Simulator s(sim::WorldModel{}, ToSimPositions(in.world));
  s.Settle();
  const sim::WorldState before = s.State();
  const int grasp = s.ChooseSourceBlock(ToSim(src));
  Eigen::Vector3d place = tgt;
  if (followed && !about_source) {
    const auto found = StablePlacementInAdvice(s, grasp, tgt, *advice.grounding, in.advice);
    if (found) place = *found;
    rec["advice"]["placement"] = JsonPoint(place);
    rec["advice"]["placement_found"] = found.has_value();
  }
  const sim::MoveResult m = s.ExecuteMove({ToSim(src), ToSim(place)});
  const sim::WorldState after = s.State();
  const Eigen::Vector3d rest = FromSim(m.rest_position);
  rec["physics"] = {{"grasped_block", m.moved_block},
                    {"rest_position", JsonPoint(rest)},
                    {"placement_error_vs_prediction", learn::BlockDistance(rest, tgt)},
                    {"target_clamped", m.target_clamped},
                    {"max_other_displacement", m.max_other_displacement / learn::kBlockSide},
                    {"fallen", m.fallen},
                    {"settled", m.settled},
                    {"sim_seconds", m.sim_seconds}};
  if (in.gold_target) rec["physics"]["placement_error_vs_gold"] = learn::BlockDistance(rest, *in.gold_target);

  if (renderer != nullptr) {
    std::string err = "x = predicted source, o = predicted target";
    if (in.gold_target) err += ", squares = gold; target error " + Fmt("%.2f", learn::BlockDistance(tgt, *in.gold_target)) + " bl";
    auto scene_of = [&](const sim::WorldState& st, const std::string& label) {
      std::vector<std::string> caption = {label + ": " + in.instruction};
      if (!in.advice.empty()) caption.push_back("advice: " + in.advice);
      caption.push_back(err);
      return EpisodeScene(s.model(), st, grasp, src, tgt, in.gold_source, in.gold_target, advice.grounding.get(),
                          in.advice, caption);
    };
    std::map<std::string, std::string> text = {{"Instruction", in.instruction}, {"Advice", in.advice}, {"Episode", rec.dump()}};
    const render::Image a = renderer->Render(scene_of(before, "before"), options);
    const render::Image b = renderer->Render(scene_of(after, "after"), options);
    render::WritePng(out_dir / "before.png", a, text);
    render::WritePng(out_dir / "after.png", b, text);
    render::WritePng(out_dir / "episode.png", render::SideBySide({a, b}), text);
    rec["images"] = {(out_dir / "before.png").string(), (out_dir / "after.png").string(), (out_dir / "episode.png").string()};
  }
  learn::WriteFileAtomic(out_dir / "episode.json", rec.dump(2) + "\n");
  return {rec};
}

}  // namespace blocks::tools
