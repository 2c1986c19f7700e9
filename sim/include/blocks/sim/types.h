// Plain data shared between sim/ and its users: positions, poses, the static world description
// (WorldModel) beside the dynamic state (WorldState), and move requests and results. SI units
// throughout: metres, kilograms, seconds, radians. Axes: x right, y up, z towards the top of the
// images; the table top is the plane y = 0, centred at the origin.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace blocks::sim {

struct Vec3 {
  double x = 0, y = 0, z = 0;  // m
};

struct Quat {
  double w = 1, x = 0, y = 0, z = 0;  // unit quaternion
};

struct BlockPose {
  Vec3 position;     // m, centre of the cube
  Quat orientation;
};

// The static description of the world. Defaults are documented in scenes/README.md.
struct WorldModel {
  double table_half_extent = 1.0;    // m; the table is 2 m x 2 m
  double table_thickness = 0.1;      // m
  double block_side = 0.1524;        // m
  double block_mass = 0.2;           // kg (a wooden cube of this size weighs ~2 kg; lighter settles faster, same statics)
  double friction = 0.8;             // Coulomb coefficient, blocks and table
  double restitution = 0.0;          // no bounce
  double time_step = 1.0 / 240.0;    // s, fixed
  int solver_iterations = 20;
  // Gripper path (kinematic): lift to clearance above the tallest stack, transfer, lower.
  double clearance = 0.05;           // m above the highest block top during transfer
  double lift_speed = 1.0;           // m/s
  double transfer_speed = 2.0;       // m/s
  double lower_speed = 0.5;          // m/s
  double release_gap = 0.001;        // m above the support when the gripper lets go
  // Rest: every block's speeds under these for rest_time, or give up after max_settle_time.
  double rest_linear_speed = 0.005;  // m/s
  double rest_angular_speed = 0.05;  // rad/s
  double rest_time = 0.1;            // s
  double max_settle_time = 4.0;      // s
};

// The dynamic state: every block's pose and the simulation clock.
struct WorldState {
  std::vector<BlockPose> blocks;
  double time = 0.0;  // s simulated
  int64_t steps = 0;
};

// How a block rests: a cube stands on a face when one of its axes is vertical; tilted (resting on
// an edge, or leaning across two stacks) when its axis nearest vertical is more than
// kTiltLimitDeg from it. A block lying on another face is flat again (counted as fallen if it
// toppled during a move, not as tilted).
inline constexpr double kTiltLimitDeg = 10.0;
struct BlockRest {
  double tilt_deg = 0.0;      // degrees between vertical and the block's axis nearest it
  std::vector<int> supports;  // what holds it up: block indices, -1 the table (in index order, -1 first)
  bool tilted() const { return tilt_deg > kTiltLimitDeg; }
  bool on_two_supports() const { return supports.size() >= 2; }
};
double TiltDegrees(const Quat& q);

struct MoveRequest {
  Vec3 source;  // m, predicted source point: the top block of the stack nearest to it in x-z is taken
  Vec3 target;  // m, predicted target point: the block is lowered at its x-z
};

// The stages of a move, in order: the start state (grasp), the gripper lifting, carrying and
// lowering the held block, and the blocks settling after release.
enum class MovePhase { kGrasp, kLift, kCarry, kLower, kSettle };
const char* MovePhaseName(MovePhase phase);

struct MoveFrame {
  MovePhase phase = MovePhase::kGrasp;
  WorldState state;
};

// Frames of a move for an animation, sampled from the simulator's own steps (recording does not
// change the physics). The first frame is the state at grasp, the last the settled state.
struct MoveRecording {
  double frame_interval = 1.0 / 20.0;  // s simulated between frames
  std::vector<MoveFrame> frames;
};

struct MoveResult {
  int moved_block = -1;             // index of the grasped block
  Vec3 grasp_point;                 // m, its position when grasped
  Vec3 release_point;               // m, where the gripper let go
  Vec3 rest_position;               // m, where it came to rest
  bool target_clamped = false;      // the target was off the table and clamped onto it
  Vec3 clamped_target;              // m, the x-z actually used
  std::vector<double> displacement; // m, every block's rest displacement from its start (moved block too)
  double max_other_displacement = 0.0;  // m, largest among the other blocks
  int fallen = 0;                   // blocks that toppled (tilt > 30 degrees) or dropped half a block during this move, and the moved block if it left the table
  // After the move, over every block on the board (what its picture shows): blocks tilted (BlockRest),
  // blocks resting on two supports (across two stacks, or a block and the table), their indices.
  int tilted = 0;
  int on_two_supports = 0;
  std::vector<int> unsteady_blocks;  // tilted or on two supports, ascending
  bool settled = false;             // came to rest before max_settle_time
  double sim_seconds = 0.0;         // s simulated by this move
  int64_t steps = 0;
  double wall_seconds = 0.0;
};

}  // namespace blocks::sim
