#include "blocks/agent/episode.h"
#include "blocks/agent/predictions.h"

#include <algorithm>

#include "blocks/agent/convert.h"
#include "blocks/learn/metric.h"
#include "blocks/sim/placement.h"

namespace blocks::agent {

namespace {

CoordinateRecord RecordOf(const CoordinatePlan& p) {
  CoordinateRecord r;
  r.unadvised = p.unadvised.prediction;
  r.prediction = p.point();
  for (const auto& s : p.steps) {
    CoordinateRecord::Step st;
    st.text = s.advice.text();
    st.kind = s.advice.kind();
    st.origin = s.advice.given.origin;
    st.named_region = s.advice.given.named_region;
    st.network = s.network;
    st.point = s.point;
    st.followed = s.followed;
    st.moved = s.moved;
    r.advice.push_back(std::move(st));
  }
  return r;
}

}  // namespace

std::optional<Eigen::Vector3d> StablePlacementInAdvice(const sim::Simulator& simulator, int moving_block,
                                                     const Eigen::Vector3d& target, const learn::GroundedAdvice& advice) {
  sim::PlacementQuery q;
  q.moving_block = moving_block;
  q.near = ToSim(target);
  std::vector<Eigen::Vector3d> candidates;
  for (const sim::Vec3& c : sim::StablePlacements(simulator.model(), simulator.State(), q)) candidates.push_back(FromSim(c));
  const learn::RegionCheck check = learn::CheckInsideWithMargin(advice, candidates, learn::kBlockInsideMargin);
  const auto it = std::find(check.accepted.begin(), check.accepted.end(), true);
  if (it == check.accepted.end()) return std::nullopt;
  return candidates[static_cast<size_t>(it - check.accepted.begin())];
}

MoveRecord RunMove(sim::Simulator& simulator, const MovePlan& plan, const MoveContext& c, sim::MoveRecording* recording) {
  MoveRecord r;
  r.name = c.name;
  r.index = c.index;
  r.task = c.task;
  r.move = c.move;
  r.instruction = c.instruction;
  r.models = c.models;
  r.protocol = c.protocol;
  r.gold = c.gold;
  r.source = RecordOf(plan.source);
  r.target = RecordOf(plan.target);
  const Eigen::Vector3d& tgt = plan.target.point();
  const Eigen::Vector3d& grasp_at = plan.source.GraspPoint();
  const int grasp = simulator.ChooseSourceBlock(ToSim(grasp_at));
  Eigen::Vector3d place = tgt;
  const AdvisedStep* advised = plan.target.restrictive();
  if (advised != nullptr && advised->followed && advised->advice.grounded != nullptr) {
    r.physics.placed_in_advised_region = true;
    if (const auto found = StablePlacementInAdvice(simulator, grasp, tgt, *advised->advice.grounded)) {
      place = *found;
      r.physics.placement_found = true;
    }
  }
  const sim::MoveResult m = simulator.ExecuteMove({ToSim(grasp_at), ToSim(place)}, recording);
  r.physics.grasped_block = m.moved_block;
  r.physics.placement = place;
  r.physics.rest = FromSim(m.rest_position);
  r.physics.target_clamped = m.target_clamped;
  r.physics.max_other_displacement = m.max_other_displacement / learn::kBlockSide;
  r.physics.fallen = m.fallen;
  r.physics.tilted = m.tilted;
  r.physics.on_two_supports = m.on_two_supports;
  r.physics.unsteady_blocks = m.unsteady_blocks;
  r.physics.settled = m.settled;
  r.physics.sim_seconds = m.sim_seconds;
  r.physics.wall_seconds = m.wall_seconds;
  return r;
}

EpisodeResult RunEpisode(const learn::World& world, const MovePlan& plan, const MoveContext& context, Frames frames) {
  EpisodeResult e;
  sim::Simulator s(e.world_model, ToSimPositions(world));
  s.Settle();
  e.before = s.State();
  sim::MoveRecording recording;
  e.record = RunMove(s, plan, context, frames == Frames::kAnimate ? &recording : nullptr);
  e.frames = std::move(recording.frames);
  e.after = s.State();
  e.plan = plan;
  return e;
}

MovePlan PlanGiven(const ModelSet& models, const learn::World& world, const std::string& instruction,
                   const std::vector<GivenAdvice>& given, const FollowSettings& follow) {
  CoordinateAdvice advice[2];
  for (const GivenAdvice& g : given) {
    const learn::Quantity about = g.about ? *g.about : learn::ReadAdviceSubject(g.text.text).about;
    advice[static_cast<int>(about)].Add(ReadAdvice(models.Coordinate(about), g.text, about));
  }
  MovePlan plan;
  for (const auto q : learn::kQuantities)
    plan.of(q) = PlanOne(models.Coordinate(q), world, instruction, advice[static_cast<int>(q)], follow);
  return plan;
}

EpisodeResult RunEpisode(const ModelSet& models, const EpisodeRequest& request, const FollowSettings& follow,
                         Frames frames) {
  const MovePlan plan = PlanGiven(models, request.world, request.context.instruction, request.advice, follow);
  MoveContext c = request.context;
  c.models = models.dir().string();
  return RunEpisode(request.world, plan, c, frames);
}

MovePlan GoldPlan(const learn::Example& ex) { return PointPlan(ex.source, ex.target); }

MoveContext ContextOf(const learn::Example& ex, const std::string& split, int index) {
  MoveContext c;
  c.name = split + " " + std::to_string(index);
  c.index = index;
  c.task = ex.task;
  c.move = ex.move;
  c.instruction = ex.instruction;
  c.gold = GoldMove{ex.source, ex.target, ex.moved_block};
  return c;
}

GoldReplay ReplayGoldMove(const learn::Example& ex, const std::string& split) {
  GoldReplay g;
  const auto positions = ToSimPositions(ex.world);
  sim::Simulator s(sim::WorldModel{}, positions);
  s.Settle();
  const sim::WorldState settled = s.State();
  for (size_t i = 0; i < positions.size(); ++i)
    g.initial_settle = std::max(g.initial_settle, sim::Distance(positions[i], settled.blocks[i].position) / learn::kBlockSide);
  MoveContext c = ContextOf(ex, split, -1);
  c.name = split + " " + ex.task + " move " + std::to_string(ex.move);
  g.record = RunMove(s, GoldPlan(ex), c);
  // Other blocks are measured against the recorded board (not the settled one), as the data has it.
  const sim::WorldState end = s.State();
  double other = 0;
  for (size_t i = 0; i < positions.size(); ++i)
    if (static_cast<int>(i) != g.record.physics.grasped_block)
      other = std::max(other, sim::Distance(positions[i], end.blocks[i].position) / learn::kBlockSide);
  g.record.physics.max_other_displacement = other;
  g.rest_error = learn::BlockDistance(g.record.physics.rest, ex.target);
  return g;
}

}  // namespace blocks::agent
