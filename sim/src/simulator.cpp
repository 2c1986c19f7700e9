#include "blocks/sim/simulator.h"

#include <btBulletDynamicsCommon.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <sstream>
#include <stdexcept>

namespace blocks::sim {

namespace {

btVector3 ToBt(const Vec3& v) {
  return {static_cast<btScalar>(v.x), static_cast<btScalar>(v.y), static_cast<btScalar>(v.z)};
}
Vec3 FromBt(const btVector3& v) { return {v.x(), v.y(), v.z()}; }

std::string Describe(const Vec3& v) {
  std::ostringstream os;
  os << "(" << v.x << ", " << v.y << ", " << v.z << ")";
  return os.str();
}

bool Finite(const Vec3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

double XzDistance(const Vec3& a, const Vec3& b) { return std::hypot(a.x - b.x, a.z - b.z); }

// Blocks start axis-aligned; the y component of the rotated up axis is 1 - 2(x^2 + z^2). More
// than 30 degrees of tilt counts as toppled (a cube lying on another face is toppled too).
bool Toppled(const Quat& q) { return 1.0 - 2.0 * (q.x * q.x + q.z * q.z) < std::cos(30.0 * M_PI / 180.0); }

// Sweep callback that ignores the held block.
struct SweepIgnoring : btCollisionWorld::ClosestConvexResultCallback {
  SweepIgnoring(const btVector3& from, const btVector3& to, const btCollisionObject* ignore)
      : ClosestConvexResultCallback(from, to), ignore_(ignore) {}
  bool needsCollision(btBroadphaseProxy* proxy) const override {
    if (static_cast<const btCollisionObject*>(proxy->m_clientObject) == ignore_) return false;
    return ClosestConvexResultCallback::needsCollision(proxy);
  }
  const btCollisionObject* ignore_;
};

}  // namespace

double Distance(const Vec3& a, const Vec3& b) {
  return std::sqrt((a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y) + (a.z - b.z) * (a.z - b.z));
}

void ValidateBlocks(const WorldModel& model, const std::vector<Vec3>& positions) {
  const double s = model.block_side;
  if (positions.empty()) throw std::invalid_argument("scene has no blocks");
  for (size_t i = 0; i < positions.size(); ++i) {
    const Vec3& p = positions[i];
    if (!Finite(p)) throw std::invalid_argument("block " + std::to_string(i) + " has a non-finite coordinate " + Describe(p));
    if (std::abs(p.x) > model.table_half_extent || std::abs(p.z) > model.table_half_extent)
      throw std::invalid_argument("block " + std::to_string(i) + " at " + Describe(p) + " is off the table (|x|, |z| <= " +
                                  std::to_string(model.table_half_extent) + " m)");
    if (p.y < s / 2 - 1e-3)
      throw std::invalid_argument("block " + std::to_string(i) + " at " + Describe(p) + " is below the table top (y >= " +
                                  std::to_string(s / 2) + " m)");
  }
  // Two axis-aligned cubes overlap when they are closer than a side on every axis; 1 mm of
  // slack accepts blocks recorded as touching.
  const double lim = s - 1e-3;
  for (size_t i = 0; i < positions.size(); ++i)
    for (size_t j = i + 1; j < positions.size(); ++j) {
      const Vec3 &a = positions[i], &b = positions[j];
      if (std::abs(a.x - b.x) < lim && std::abs(a.y - b.y) < lim && std::abs(a.z - b.z) < lim)
        throw std::invalid_argument("blocks " + std::to_string(i) + " " + Describe(a) + " and " + std::to_string(j) + " " +
                                    Describe(b) + " overlap");
    }
}

// Members in creation order: destruction runs in reverse, bodies before the world before the
// solver and dispatcher, as Bullet requires.
struct Simulator::Bullet {
  std::unique_ptr<btDefaultCollisionConfiguration> config;
  std::unique_ptr<btCollisionDispatcher> dispatcher;
  std::unique_ptr<btDbvtBroadphase> broadphase;
  std::unique_ptr<btSequentialImpulseConstraintSolver> solver;
  std::unique_ptr<btDiscreteDynamicsWorld> world;
  std::unique_ptr<btBoxShape> table_shape;
  std::unique_ptr<btBoxShape> block_shape;
  std::unique_ptr<btBoxShape> sweep_shape;  // slightly narrower than a block: side neighbours are not hits
  std::unique_ptr<btDefaultMotionState> table_motion;
  std::unique_ptr<btRigidBody> table;
  std::vector<std::unique_ptr<btDefaultMotionState>> motions;
  std::vector<std::unique_ptr<btRigidBody>> blocks;
  btVector3 block_inertia;

  ~Bullet() {
    // Bodies leave the world before they are destroyed.
    for (auto& b : blocks)
      if (b) world->removeRigidBody(b.get());
    if (table) world->removeRigidBody(table.get());
  }
};

Simulator::Simulator(const WorldModel& model, const std::vector<Vec3>& positions) : model_(model) {
  ValidateBlocks(model, positions);
  auto b = std::make_unique<Bullet>();
  // Bullet's default pools hold 4,096 manifolds and 4,096 collision algorithms, cleared at every
  // construction (about a tenth of an episode's time); a table with 20 blocks needs a few dozen.
  // A full pool falls back to the heap, so the size changes only where objects live, not a result.
  btDefaultCollisionConstructionInfo pools;
  pools.m_defaultMaxPersistentManifoldPoolSize = 256;
  pools.m_defaultMaxCollisionAlgorithmPoolSize = 256;
  b->config = std::make_unique<btDefaultCollisionConfiguration>(pools);
  b->dispatcher = std::make_unique<btCollisionDispatcher>(b->config.get());
  b->broadphase = std::make_unique<btDbvtBroadphase>();
  b->solver = std::make_unique<btSequentialImpulseConstraintSolver>();
  b->world = std::make_unique<btDiscreteDynamicsWorld>(b->dispatcher.get(), b->broadphase.get(), b->solver.get(),
                                                       b->config.get());
  b->world->setGravity(btVector3(0, -9.81f, 0));
  b->world->getSolverInfo().m_numIterations = model.solver_iterations;
  const auto h = static_cast<btScalar>(model.block_side / 2);
  b->table_shape = std::make_unique<btBoxShape>(btVector3(static_cast<btScalar>(model.table_half_extent),
                                                          static_cast<btScalar>(model.table_thickness / 2),
                                                          static_cast<btScalar>(model.table_half_extent)));
  b->block_shape = std::make_unique<btBoxShape>(btVector3(h, h, h));
  b->block_shape->setMargin(0.001f);
  b->sweep_shape = std::make_unique<btBoxShape>(btVector3(h - 0.004f, h, h - 0.004f));
  b->sweep_shape->setMargin(0.001f);
  btTransform tt;
  tt.setIdentity();
  tt.setOrigin(btVector3(0, static_cast<btScalar>(-model.table_thickness / 2), 0));
  b->table_motion = std::make_unique<btDefaultMotionState>(tt);
  b->table = std::make_unique<btRigidBody>(
      btRigidBody::btRigidBodyConstructionInfo(0, b->table_motion.get(), b->table_shape.get()));
  b->table->setFriction(static_cast<btScalar>(model.friction));
  b->table->setRestitution(static_cast<btScalar>(model.restitution));
  b->world->addRigidBody(b->table.get());
  b->block_inertia = btVector3(0, 0, 0);
  b->block_shape->calculateLocalInertia(static_cast<btScalar>(model.block_mass), b->block_inertia);
  for (const Vec3& p : positions) {
    btTransform t;
    t.setIdentity();
    t.setOrigin(ToBt(p));
    b->motions.push_back(std::make_unique<btDefaultMotionState>(t));
    btRigidBody::btRigidBodyConstructionInfo info(static_cast<btScalar>(model.block_mass), b->motions.back().get(),
                                                  b->block_shape.get(), b->block_inertia);
    info.m_friction = static_cast<btScalar>(model.friction);
    info.m_restitution = static_cast<btScalar>(model.restitution);
    b->blocks.push_back(std::make_unique<btRigidBody>(info));
    b->world->addRigidBody(b->blocks.back().get());
  }
  bullet_ = std::move(b);
}

Simulator::~Simulator() = default;

int Simulator::num_blocks() const { return static_cast<int>(bullet_->blocks.size()); }

const char* MovePhaseName(MovePhase phase) {
  switch (phase) {
    case MovePhase::kGrasp: return "grasp";
    case MovePhase::kLift: return "lift";
    case MovePhase::kCarry: return "carry";
    case MovePhase::kLower: return "lower";
    case MovePhase::kSettle: return "settle";
  }
  return "?";
}

void Simulator::Step() {
  bullet_->world->stepSimulation(static_cast<btScalar>(model_.time_step), 0);  // one fixed step
  time_ += model_.time_step;
  ++steps_;
  // Half a step of slack: frame times stay on the step grid without drifting a step late.
  if (recording_ != nullptr && time_ - last_frame_time_ >= recording_->frame_interval - model_.time_step / 2) RecordFrame();
}

void Simulator::SetPhase(MovePhase phase) { phase_ = phase; }

void Simulator::RecordFrame() {
  recording_->frames.push_back({phase_, State()});
  last_frame_time_ = time_;
}

WorldState Simulator::State() const {
  WorldState s;
  s.time = time_;
  s.steps = steps_;
  for (const auto& body : bullet_->blocks) {
    btTransform t;
    body->getMotionState()->getWorldTransform(t);
    const btQuaternion q = t.getRotation();
    s.blocks.push_back({FromBt(t.getOrigin()), {q.w(), q.x(), q.y(), q.z()}});
  }
  return s;
}

bool Simulator::Settle() {
  const int need = std::max(1, static_cast<int>(std::ceil(model_.rest_time / model_.time_step)));
  const int limit = static_cast<int>(std::ceil(model_.max_settle_time / model_.time_step));
  int calm = 0;
  for (int i = 0; i < limit; ++i) {
    Step();
    bool still = true;
    for (const auto& body : bullet_->blocks) {
      if (body->isKinematicObject()) continue;
      if (body->getLinearVelocity().length() > model_.rest_linear_speed ||
          body->getAngularVelocity().length() > model_.rest_angular_speed) {
        still = false;
        break;
      }
    }
    calm = still ? calm + 1 : 0;
    if (calm >= need) return true;
  }
  return false;
}

int Simulator::ChooseSourceBlock(const Vec3& source) const {
  if (!Finite(source)) throw std::invalid_argument("source point " + Describe(source) + " is not finite");
  const WorldState s = State();
  // Nearest block in x-z, then the top of its stack: the highest block whose footprint overlaps it.
  int nearest = 0;
  for (int i = 1; i < static_cast<int>(s.blocks.size()); ++i)
    if (XzDistance(s.blocks[i].position, source) < XzDistance(s.blocks[nearest].position, source)) nearest = i;
  int top = nearest;
  bool changed = true;
  while (changed) {
    changed = false;
    for (int i = 0; i < static_cast<int>(s.blocks.size()); ++i) {
      const Vec3& a = s.blocks[top].position;
      const Vec3& b = s.blocks[i].position;
      if (b.y > a.y + model_.block_side / 2 && std::abs(b.x - a.x) < model_.block_side &&
          std::abs(b.z - a.z) < model_.block_side && b.y < a.y + 1.5 * model_.block_side) {
        top = i;
        changed = true;
      }
    }
  }
  return top;
}

MoveResult Simulator::ExecuteMove(const MoveRequest& request, MoveRecording* recording) {
  const auto wall0 = std::chrono::steady_clock::now();
  if (!Finite(request.target)) throw std::invalid_argument("target point " + Describe(request.target) + " is not finite");
  if (recording != nullptr && !(recording->frame_interval > 0))
    throw std::invalid_argument("frame interval " + std::to_string(recording->frame_interval) + " s is not positive");
  // Recording stops however the move ends (a throw below leaves no dangling pointer).
  struct StopRecording {
    Simulator* s;
    ~StopRecording() { s->recording_ = nullptr; }
  } stop{this};
  recording_ = recording;
  phase_ = MovePhase::kGrasp;
  if (recording_ != nullptr) {
    recording_->frames.clear();
    RecordFrame();
  }
  MoveResult r;
  const WorldState start = State();
  const double t0 = time_;
  const int64_t s0 = steps_;
  r.moved_block = ChooseSourceBlock(request.source);
  btRigidBody* held = bullet_->blocks[static_cast<size_t>(r.moved_block)].get();
  btDefaultMotionState* held_motion = bullet_->motions[static_cast<size_t>(r.moved_block)].get();
  r.grasp_point = start.blocks[static_cast<size_t>(r.moved_block)].position;

  // Clamp the target's x-z so the whole block lies on the table.
  const double lim = model_.table_half_extent - model_.block_side / 2;
  r.clamped_target = request.target;
  r.clamped_target.x = std::clamp(request.target.x, -lim, lim);
  r.clamped_target.z = std::clamp(request.target.z, -lim, lim);
  r.target_clamped = r.clamped_target.x != request.target.x || r.clamped_target.z != request.target.z;

  // Make the held block kinematic: the gripper drives it.
  bullet_->world->removeRigidBody(held);
  held->setCollisionFlags(held->getCollisionFlags() | btCollisionObject::CF_KINEMATIC_OBJECT);
  held->setMassProps(0, btVector3(0, 0, 0));
  held->setLinearVelocity(btVector3(0, 0, 0));
  held->setAngularVelocity(btVector3(0, 0, 0));
  held->setActivationState(DISABLE_DEACTIVATION);
  bullet_->world->addRigidBody(held);

  double top = 0.0;
  for (size_t i = 0; i < start.blocks.size(); ++i)
    if (static_cast<int>(i) != r.moved_block) top = std::max(top, start.blocks[i].position.y + model_.block_side / 2);
  const double carry_y = std::max(top, r.grasp_point.y + model_.block_side / 2) + model_.clearance + model_.block_side / 2;

  btTransform pose;
  held_motion->getWorldTransform(pose);
  const btQuaternion rot = pose.getRotation();
  auto drive = [&](const Vec3& from, const Vec3& to, double speed) {
    const double len = Distance(from, to);
    const int n = std::max(1, static_cast<int>(std::ceil(len / speed / model_.time_step)));
    for (int i = 1; i <= n; ++i) {
      const double a = static_cast<double>(i) / n;
      const Vec3 p{from.x + a * (to.x - from.x), from.y + a * (to.y - from.y), from.z + a * (to.z - from.z)};
      btTransform t(rot, ToBt(p));
      held_motion->setWorldTransform(t);
      held->setWorldTransform(t);
      Step();
    }
  };
  const Vec3 up{r.grasp_point.x, carry_y, r.grasp_point.z};
  const Vec3 over{r.clamped_target.x, carry_y, r.clamped_target.z};
  SetPhase(MovePhase::kLift);
  drive(r.grasp_point, up, model_.lift_speed);
  SetPhase(MovePhase::kCarry);
  drive(up, over, model_.transfer_speed);
  // Find what is under the target: sweep the (slightly narrowed) block straight down.
  btTransform from(rot, ToBt(over));
  btTransform to(rot, btVector3(over.x, static_cast<btScalar>(model_.block_side / 2 - 0.01), over.z));
  SweepIgnoring cb(from.getOrigin(), to.getOrigin(), held);
  bullet_->world->convexSweepTest(bullet_->sweep_shape.get(), from, to, cb);
  double rest_y = model_.block_side / 2;
  if (cb.hasHit()) rest_y = std::max(rest_y, over.y + cb.m_closestHitFraction * (to.getOrigin().y() - over.y));
  r.release_point = {over.x, rest_y + model_.release_gap, over.z};
  SetPhase(MovePhase::kLower);
  drive(over, r.release_point, model_.lower_speed);
  SetPhase(MovePhase::kSettle);

  // Release: the block becomes dynamic again, at rest.
  bullet_->world->removeRigidBody(held);
  held->setCollisionFlags(held->getCollisionFlags() & ~btCollisionObject::CF_KINEMATIC_OBJECT);
  held->setMassProps(static_cast<btScalar>(model_.block_mass), bullet_->block_inertia);
  held->updateInertiaTensor();
  held->setLinearVelocity(btVector3(0, 0, 0));
  held->setAngularVelocity(btVector3(0, 0, 0));
  held->forceActivationState(ACTIVE_TAG);
  bullet_->world->addRigidBody(held);
  for (auto& body : bullet_->blocks) body->activate(true);
  r.settled = Settle();

  const WorldState end = State();
  if (recording_ != nullptr && recording_->frames.back().state.steps != end.steps) RecordFrame();
  r.rest_position = end.blocks[static_cast<size_t>(r.moved_block)].position;
  for (size_t i = 0; i < end.blocks.size(); ++i) {
    const double d = Distance(start.blocks[i].position, end.blocks[i].position);
    r.displacement.push_back(d);
    if (static_cast<int>(i) == r.moved_block) {
      // Released on another block's edge near the table's edge, the moved block can tip off the table.
      if (end.blocks[i].position.y < 0) ++r.fallen;
      continue;
    }
    r.max_other_displacement = std::max(r.max_other_displacement, d);
    // Fell during this move: a block lying on its side since an earlier move is not counted again.
    if ((Toppled(end.blocks[i].orientation) && !Toppled(start.blocks[i].orientation)) ||
        end.blocks[i].position.y < start.blocks[i].position.y - model_.block_side / 2)
      ++r.fallen;
  }
  // How the board rests now (reading the contacts changes nothing in the simulation).
  const std::vector<BlockRest> rests = Rests();
  for (size_t i = 0; i < rests.size(); ++i) {
    r.tilted += rests[i].tilted();
    r.on_two_supports += rests[i].on_two_supports();
    if (rests[i].tilted() || rests[i].on_two_supports()) r.unsteady_blocks.push_back(static_cast<int>(i));
  }
  r.sim_seconds = time_ - t0;
  r.steps = steps_ - s0;
  r.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return r;
}

double TiltDegrees(const Quat& q) {
  // The world-y components of the block's three axes; the largest in magnitude is the axis nearest vertical.
  const double ax = 2 * (q.x * q.y + q.w * q.z), ay = 1 - 2 * (q.x * q.x + q.z * q.z), az = 2 * (q.y * q.z - q.w * q.x);
  const double c = std::min(1.0, std::max({std::abs(ax), std::abs(ay), std::abs(az)}));
  return std::acos(c) * 180.0 / M_PI;
}

std::vector<BlockRest> Simulator::Rests() const {
  const WorldState s = State();
  std::vector<BlockRest> out(s.blocks.size());
  for (size_t i = 0; i < s.blocks.size(); ++i) out[i].tilt_deg = TiltDegrees(s.blocks[i].orientation);
  auto index = [&](const btCollisionObject* o) -> int {
    if (o == bullet_->table.get()) return -1;
    for (size_t i = 0; i < bullet_->blocks.size(); ++i)
      if (bullet_->blocks[i].get() == o) return static_cast<int>(i);
    return -2;  // not a block or the table
  };
  // A contact whose normal is mostly vertical: the lower body supports the upper one.
  btDispatcher* d = bullet_->world->getDispatcher();
  for (int m = 0; m < d->getNumManifolds(); ++m) {
    const btPersistentManifold* pm = d->getManifoldByIndexInternal(m);
    const int a = index(pm->getBody0()), b = index(pm->getBody1());
    if (a == -2 || b == -2) continue;
    for (int k = 0; k < pm->getNumContacts(); ++k) {
      const btManifoldPoint& pt = pm->getContactPoint(k);
      if (pt.getDistance() > 0.002f) continue;
      const double ny = pt.m_normalWorldOnB.y();  // from B towards A
      int upper = -2, lower = -2;
      if (ny > 0.5) upper = a, lower = b;
      else if (ny < -0.5) upper = b, lower = a;
      if (upper < 0) continue;
      auto& sup = out[static_cast<size_t>(upper)].supports;
      if (std::find(sup.begin(), sup.end(), lower) == sup.end()) sup.push_back(lower);
    }
  }
  for (auto& r : out) std::sort(r.supports.begin(), r.supports.end());
  return out;
}

uint64_t HashState(const WorldState& state) {
  uint64_t h = 1469598103934665603ULL;
  auto mix = [&](double v) {
    uint64_t bits;
    std::memcpy(&bits, &v, sizeof bits);
    for (int i = 0; i < 8; ++i) {
      h ^= (bits >> (8 * i)) & 0xFF;
      h *= 1099511628211ULL;
    }
  };
  for (const auto& b : state.blocks) {
    mix(b.position.x);
    mix(b.position.y);
    mix(b.position.z);
    mix(b.orientation.w);
    mix(b.orientation.x);
    mix(b.orientation.y);
    mix(b.orientation.z);
  }
  return h;
}

}  // namespace blocks::sim
