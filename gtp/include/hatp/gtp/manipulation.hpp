#pragma once
// The geometric tasks: pick, place, give (hand-over), show, makeAccessible, reach and navigate
// as one family. Each enumerates seeded candidates (grasps, placements, hand-over poses, goal
// poses), tries them in order from `firstCandidate` and returns the first that works with what
// it computed: the candidate, the arm motions, the grasp or placement, and the changes the task
// makes to the world (applyChanges). The world is left as it was.
//
// Conventions: a hand approaches along its tool frame's +x axis and closes across its y axis
// (EndEffector::maxOpening is the widest object it closes on). A robot's arm goes back to its
// navigation posture (the carry posture) after pick, place and hand-over, holding what it has.
// Humans (the shipped 4-joint arm has no wrist) reach grasp points by position only and keep
// the arm where it took the object.
#include <Eigen/Geometry>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <vector>

#include "hatp/gtp/geometry.hpp"
#include "hatp/gtp/kinematics.hpp"
#include "hatp/gtp/motion.hpp"
#include "hatp/gtp/navigation.hpp"
#include "hatp/gtp/visibility.hpp"

namespace hatp::gtp {

class GeometricWorld;

struct Grasp {
  int effector = -1;  // of the agent that grasps (sampleGrasps leaves it -1)
  Eigen::Isometry3d objectToTool = Eigen::Isometry3d::Identity();  // tool pose, object frame
  std::string label;                                               // "top", "side", ...
};

// Grasps of a primitive shape by a hand of this opening, in the shape's frame: boxes from each
// face with the hand closing across a narrow enough extent (several offsets and both wrist
// turns), cylinders around the side and from the ends, spheres from 14 directions. Empty when
// the shape is too wide everywhere. Deterministic.
std::vector<Grasp> sampleGrasps(const Shape& shape, double maxOpening);

// Stable resting poses of an object on a support (a face down on the top, a seeded yaw and
// position, the footprint inside the support's region), preferred face first. Not checked for
// collisions.
std::vector<Eigen::Isometry3d> samplePlacements(const GeometricWorld& world, int object,
                                                int support, int count, uint64_t seed);

// WorldChange (one change a task makes to the world) is in motion.hpp.
void applyChanges(GeometricWorld& world, const std::vector<WorldChange>& changes);

struct TaskOptions {
  uint32_t seed = 1;
  int firstCandidate = 0;          // the candidates before it are skipped (alternatives)
  int maxCandidates = 48;          // tried at most
  int effector = -1;               // -1: any of the agent's end effectors
  double approachDistance = 0.08;  // m, pre-grasp / retreat along the tool's x axis
  double liftHeight = 0.05;        // m, after grasping / above a placement
  int placementSamples = 40;       // per support
  int handoverSamples = 24;
  bool planMotions = true;  // false: poses and IK only (a cheaper check)
  IkOptions ik = defaultIk();
  ArmMotionOptions motion;
  NavigateOptions navigate;
  VisibilityOptions visibility;
  static IkOptions defaultIk() {
    IkOptions o;
    o.restarts = 20;
    o.positionTolerance = 5e-4;
    o.orientationTolerance = 5e-3;
    return o;
  }
};

struct TaskResult {
  bool ok = false;
  std::string task;    // "pick", "place", "give", "show", "makeAccessible", "reach", "navigate"
  std::string reason;  // when !ok
  int candidate = -1;  // the candidate used
  int candidates = 0;  // how many there are
  std::optional<Grasp> grasp;       // pick, reach; give: the giver's (as held)
  std::optional<Grasp> otherGrasp;  // give: the receiver's; makeAccessible: the target's
  std::optional<Eigen::Isometry3d> objectPose;  // place, give, show, makeAccessible (world)
  std::vector<ArmPath> motions;
  std::vector<Pose2> basePath;  // navigate
  std::vector<WorldChange> changes;
  size_t checks = 0;  // collision checks in arm motions
  double seconds = 0;
  nlohmann::json toJson(const GeometricWorld& world) const;
};

TaskResult pickTask(GeometricWorld& world, int agent, int object, const TaskOptions& options = {});
TaskResult placeTask(GeometricWorld& world, int agent, int object, int support,
                     const TaskOptions& options = {});
TaskResult giveTask(GeometricWorld& world, int giver, int object, int receiver,
                    const TaskOptions& options = {});
// The agent holds the object up where the viewer sees it (ray casts against Bullet and the
// occupancy map); the arm stays there.
TaskResult showTask(GeometricWorld& world, int agent, int object, int viewer,
                    const TaskOptions& options = {});
// The agent places what it holds on `support` (-1: any support) where `target` can grasp it
// from where it stands.
TaskResult makeAccessibleTask(GeometricWorld& world, int agent, int object, int target,
                              int support = -1, const TaskOptions& options = {});
// Whether the agent can grasp the object from where it stands (IK, collision-free; no motion).
TaskResult reachTask(GeometricWorld& world, int agent, int object, const TaskOptions& options = {});
// navigate to a location; a region's candidates are sampled goal poses, a pose has one.
TaskResult navigateTask(GeometricWorld& world, int agent, int location,
                        const TaskOptions& options = {});

}  // namespace hatp::gtp
