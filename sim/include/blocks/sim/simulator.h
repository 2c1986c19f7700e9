// The Bullet rigid-body world: a table and cubes. One Simulator owns the whole Bullet world
// (RAII, members destroyed in reverse creation order); no Bullet type leaves sim/.
#pragma once

#include <memory>
#include <vector>

#include "blocks/sim/types.h"

namespace blocks::sim {

class Simulator {
 public:
  // Builds a scene with blocks at `positions` (axis-aligned). Throws std::invalid_argument naming
  // the block (and value) for a non-finite coordinate, a block off the table or below its top, or
  // two overlapping blocks.
  Simulator(const WorldModel& model, const std::vector<Vec3>& positions);
  ~Simulator();
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;

  // Steps until every block is at rest (or max_settle_time). Returns true if it came to rest.
  bool Settle();

  // Grasps the top block of the stack nearest to `request.source` (x-z distance), lifts it,
  // carries it above everything, lowers it at the target's x-z onto whatever is there, releases
  // and settles. Throws std::invalid_argument on non-finite points (or a frame_interval that is
  // not positive). With `recording`, its frames are replaced by the move's (MoveRecording).
  MoveResult ExecuteMove(const MoveRequest& request, MoveRecording* recording = nullptr);

  const WorldModel& model() const { return model_; }
  WorldState State() const;
  int num_blocks() const;

  // How every block rests now (its tilt and its supports, from the contacts of the last step).
  std::vector<BlockRest> Rests() const;

  // The index of the block that would be grasped for this source point (no simulation).
  int ChooseSourceBlock(const Vec3& source) const;

 private:
  struct Bullet;  // Bullet objects, in creation order
  WorldModel model_;
  std::unique_ptr<Bullet> bullet_;
  double time_ = 0.0;
  int64_t steps_ = 0;
  MoveRecording* recording_ = nullptr;  // during ExecuteMove only
  MovePhase phase_ = MovePhase::kGrasp;
  double last_frame_time_ = 0.0;  // s
  void Step();
  void SetPhase(MovePhase phase);
  void RecordFrame();
};

// FNV-1a over the bit patterns of every pose: a determinism fingerprint.
uint64_t HashState(const WorldState& state);

// Validation shared by the simulator and scene loading; throws std::invalid_argument.
void ValidateBlocks(const WorldModel& model, const std::vector<Vec3>& positions);

double Distance(const Vec3& a, const Vec3& b);

}  // namespace blocks::sim
