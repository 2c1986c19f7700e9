// Executing a planned move in physics, and its record: what was predicted, what advice was given
// and how it was followed, where the block was put down and came to rest, and the errors. The
// record's JSON is written and read in one place (record.cpp).
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "blocks/agent/models.h"
#include "blocks/agent/plan.h"
#include "blocks/agent/protocol.h"
#include "blocks/agent/success.h"
#include "blocks/learn/data.h"
#include "blocks/sim/simulator.h"
#include "blocks/sim/types.h"

namespace blocks::agent {

struct GoldMove {
  Eigen::Vector3d source = Eigen::Vector3d::Zero();  // m
  Eigen::Vector3d target = Eigen::Vector3d::Zero();  // m
  int block = -1;  // the moved block's index, -1 when unknown
};

// A coordinate as recorded: the network alone, each advice step, and the final point.
struct CoordinateRecord {
  Eigen::Vector3d unadvised = Eigen::Vector3d::Zero();  // m
  Eigen::Vector3d prediction = Eigen::Vector3d::Zero(); // m, final
  struct Step {
    std::string text;
    AdviceKind kind = AdviceKind::kRestrictive;
    AdviceOrigin origin = AdviceOrigin::kTyped;
    std::optional<learn::RegionSet> named_region;
    Eigen::Vector3d network = Eigen::Vector3d::Zero();  // m
    Eigen::Vector3d point = Eigen::Vector3d::Zero();    // m
    bool followed = false;
    bool moved = false;
  };
  std::vector<Step> advice;
  // The region the final restrictive advice named, when its sentence was generated to name one.
  std::optional<learn::RegionSet> AdvisedRegion() const;
};

struct PhysicsRecord {
  int grasped_block = -1;
  Eigen::Vector3d placement = Eigen::Vector3d::Zero();  // m, where the block was lowered (x-z)
  bool placed_in_advised_region = false;  // followed target advice: a stable spot inside its region was sought
  bool placement_found = false;           // ... and found (else the followed target itself)
  Eigen::Vector3d rest = Eigen::Vector3d::Zero();       // m
  bool target_clamped = false;
  double max_other_displacement = 0;  // block lengths
  int fallen = 0;
  // After the move, over the whole board (sim::MoveResult): blocks tilted more than 10 degrees,
  // blocks resting on two supports, and their indices. nullopt: a record written before these
  // were recorded.
  std::optional<int> tilted, on_two_supports;
  std::vector<int> unsteady_blocks;
  bool settled = false;
  double sim_seconds = 0;   // s simulated
  double wall_seconds = 0;  // s
};

struct MoveRecord {
  std::string name;          // e.g. "test 90"
  int index = -1;            // example index in its split, -1 for none
  std::string task;          // the corpus task, "" for none
  int move = -1;
  std::string instruction;
  std::string models;        // model directory, "" for gold moves
  Protocol protocol = Protocol::kNone;
  CoordinateRecord source, target;
  std::optional<GoldMove> gold;
  PhysicsRecord physics;
  std::vector<std::string> images;  // written beside the record by the command
  const CoordinateRecord& of(learn::Quantity q) const { return q == learn::Quantity::kSource ? source : target; }
  // Errors (block lengths); need gold.
  double ModelError(learn::Quantity q) const;
  double PlacementErrorVsGold() const;
  double PlacementErrorVsPrediction() const;
  // Whether the block came to rest in the region the target advice named (nullopt: no such advice).
  std::optional<bool> RestInAdvisedRegion() const;
};

nlohmann::json ToJson(const MoveRecord& r);
// Throws std::runtime_error naming the missing or mistyped field.
MoveRecord MoveRecordFromJson(const nlohmann::json& j);

// What RunMove needs besides the plan.
struct MoveContext {
  std::string name;
  int index = -1;
  std::string task;
  int move = -1;
  std::string instruction;
  std::string models;
  Protocol protocol = Protocol::kNone;
  std::optional<GoldMove> gold;
};

// Executes the plan in `simulator` (its current state is the board): grasps the top block of the
// stack nearest the source point; where the target followed restrictive advice, lowers the block
// at the nearest stable spot that the advice's region holds whole (StablePlacementInAdvice),
// otherwise at the target point; records the move. With `recording`, the move's frames for an
// animation (sim::MoveRecording).
MoveRecord RunMove(sim::Simulator& simulator, const MovePlan& plan, const MoveContext& context,
                   sim::MoveRecording* recording = nullptr);

// Following advice about the target, the block goes down at the stable placement (clear table or
// a stack's top, sim::StablePlacements) nearest `target` that the advice's region holds whole
// (learn::CheckInsideWithMargin, learn::kBlockInsideMargin): lowered half onto another block, it
// would tip off, possibly out of the region. nullopt when no such placement exists.
std::optional<Eigen::Vector3d> StablePlacementInAdvice(const sim::Simulator& simulator, int moving_block,
                                                     const Eigen::Vector3d& target, const learn::GroundedAdvice& advice);

// An episode on a recorded board: a fresh simulator, settled, the plan executed. The states before
// and after the move are kept for images.
struct EpisodeResult {
  MoveRecord record;
  sim::WorldModel world_model;
  sim::WorldState before, after;
  MovePlan plan;  // with the grounded advice (for the image overlay)
  std::vector<sim::MoveFrame> frames;  // the move's animation frames, when asked for (kAnimate)
};
enum class Frames { kNone, kAnimate };
EpisodeResult RunEpisode(const learn::World& world, const MovePlan& plan, const MoveContext& context,
                         Frames frames = Frames::kNone);

// An episode of one instruction with the models, and the advice given to them (typed, or from a
// person who knows the gold move): read, planned, executed in a fresh simulator.
struct GivenAdvice {
  AdviceText text;
  // The coordinate it is about; nullopt: from its words (learn::ReadAdviceSubject).
  std::optional<learn::Quantity> about;
};
struct EpisodeRequest {
  learn::World world;
  MoveContext context;  // instruction, name, gold (optional)
  std::vector<GivenAdvice> advice;
};
// The models' plan for one instruction with the advice given (read, then PlanOne per coordinate).
// Throws std::invalid_argument for an empty instruction or advice the models cannot take or do not
// understand (naming it).
MovePlan PlanGiven(const ModelSet& models, const learn::World& world, const std::string& instruction,
                   const std::vector<GivenAdvice>& advice, const FollowSettings& follow);
// Throws std::invalid_argument for an empty instruction, advice the models cannot take or do not
// understand (naming it), or a board the simulator refuses (naming the block).
EpisodeResult RunEpisode(const ModelSet& models, const EpisodeRequest& request, const FollowSettings& follow,
                         Frames frames = Frames::kNone);

// A gold move replayed: the recorded board settled, the recorded move executed. `initial_settle`:
// the largest distance (block lengths) a block moved while the recorded board settled.
struct GoldReplay {
  MoveRecord record;
  double initial_settle = 0;
  double rest_error = 0;  // block lengths, rest position vs recorded target
};
GoldReplay ReplayGoldMove(const learn::Example& example, const std::string& split);

// The plan of a recorded move: its gold source and target, no advice.
MovePlan GoldPlan(const learn::Example& example);
MoveContext ContextOf(const learn::Example& example, const std::string& split, int index);

}  // namespace blocks::agent

namespace blocks::agent {

// What a batch of episodes (simulate, merge) adds up to.
struct RunSummary {
  int episodes = 0;
  learn::ErrorSummary model_source, model_target;       // block lengths
  learn::ErrorSummary placement_vs_gold, placement_vs_prediction, max_other_displacement;
  int blocks_fallen = 0;
  // Blocks tilted, or resting on two supports, after each episode's move (summed), the episodes
  // with any such block, and the episodes whose records predate these fields.
  int blocks_tilted = 0, blocks_on_two_supports = 0, episodes_unsteady = 0, unsteady_not_recorded = 0;
  int grasped_gold_block = 0;
  int targets_clamped = 0;
  int target_advice_given = 0;      // episodes whose target got advice naming a region
  int rest_in_advised_region = 0;   // ... and whose block came to rest inside it
  // success.h: the right block within 1 block length of the gold target, and the right block alone,
  // each with its interval over the moves.
  RateEstimate success, right_block;
};
// Throws std::invalid_argument for no records or a record without gold.
RunSummary Summarize(const std::vector<MoveRecord>& records);
nlohmann::json ToJson(const RunSummary& s);
// {"count", "n", "rate_percent", "ci95": [lo, hi]}
nlohmann::json RateJson(const RateEstimate& r);

}  // namespace blocks::agent
