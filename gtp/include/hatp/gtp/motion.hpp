#pragma once
// Arm motions in joint space: collision-free paths of one end effector's chain, found by OMPL's
// RRTConnect over the chain's joints (a RealVectorStateSpace within the joint limits) and
// shortened by OMPL's path simplifier. What the agent holds moves with it and is checked too.
// Seeded: the same query in the same world gives the same path.
#include <Eigen/Geometry>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "hatp/gtp/geometry.hpp"

namespace hatp::gtp {

class GeometricWorld;
struct CollisionQuery;
struct CollisionReport;

// One change a task makes to the world, applied in order by applyChanges (manipulation.hpp).
struct WorldChange {
  enum class Kind { Base, Joints, Hold, Place };
  Kind kind = Kind::Joints;
  int agent = -1;
  int object = -1;
  int link = -1;                                           // Hold
  Pose2 base;                                              // Base
  Eigen::VectorXd joints;                                  // Joints: the agent's whole joint vector
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  // Hold: link -> object; Place: world
};

struct ArmMotionOptions {
  double timeLimit = 0.5;           // s, for RRTConnect
  double simplifyTimeLimit = 0.05;  // s; 0: no simplification
  uint32_t seed = 1;
  double resolution = 0.03;  // rad (or m) of joint motion between checked states
  bool tryDirect = true;     // check the straight joint-space segment before planning
};

// A joint-space path of one chain (its joints in chain order, from base to tip).
struct ArmPath {
  int agent = -1;
  int effector = -1;
  std::string label;  // "reach", "approach", "lift", "retreat", ...
  std::vector<Eigen::VectorXd> waypoints;
  bool planned = false;  // true: from RRTConnect; false: a checked straight segment
  // For re-checking the stored motion later (recheck.hpp): the object the hand was allowed to
  // touch, and the world as the task had changed it when this motion was checked (changes on
  // top of the world before the task: the other arm moved, the object held or released...).
  int ignoreObject = -1;
  std::vector<WorldChange> context;
  nlohmann::json toJson(const GeometricWorld& world) const;
};

struct ArmMotionResult {
  bool ok = false;
  std::string reason;
  ArmPath path;
  double seconds = 0;
  size_t checks = 0;
};

// The chain's joints in the agent's current configuration.
Eigen::VectorXd chainJoints(const GeometricWorld& world, int agent, int effector);

// Whether the agent with this chain configuration (other joints as they are), and what it
// holds, is collision-free (self and world). The world is left unchanged. `ignoreObject` (if
// >= 0) is not checked against the links near the hand (the hand touching what it grasps); for
// a human, the hand is then checked against other agents only.
bool armStateValid(GeometricWorld& world, int agent, int effector, const Eigen::VectorXd& chainQ,
                   int ignoreObject = -1, std::string* why = nullptr);

// The straight joint-space segment from a to b, checked every `resolution`.
bool armSegmentValid(GeometricWorld& world, int agent, int effector, const Eigen::VectorXd& a,
                     const Eigen::VectorXd& b, double resolution = 0.03, int ignoreObject = -1,
                     std::string* why = nullptr, size_t* checks = nullptr);

// The stored path in the world as it is (what it holds, other agents, the occupancy map),
// every `resolution` between waypoints (its own context is not applied: recheck.hpp does that).
// On a collision, `report` gets every contact of the first colliding state.
bool armPathValid(GeometricWorld& world, const ArmPath& path, double resolution,
                  CollisionReport* report = nullptr);

// A collision-free path from the chain's current joints to `goal`.
ArmMotionResult planArmMotion(GeometricWorld& world, int agent, int effector,
                              const Eigen::VectorXd& goal, const ArmMotionOptions& options = {});
// From `start` (the agent is moved there first and put back afterwards).
ArmMotionResult planArmMotion(GeometricWorld& world, int agent, int effector,
                              const Eigen::VectorXd& start, const Eigen::VectorXd& goal,
                              const ArmMotionOptions& options);

}  // namespace hatp::gtp
