#pragma once
// Live updates against stored geometric solutions: where the world changed (an occupancy update
// or a scene update), where each stored solution of a plan goes (its swept volume, as boxes),
// and the re-check of those whose volume meets the change, in the world as it is now, naming the
// obstacle (a body, or the occupied voxels) that breaks them.
//
// A plan's solutions are stored in plan order (StoredPlan). The world each one is re-checked in
// is the world now with the changes of the earlier stored steps applied (from `from` on: the
// earlier ones are executed), so a moved desk stays moved and the book is in the hand that
// picked it. Not thread-safe (it moves the world and puts it back).
#include <Eigen/Geometry>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <utility>
#include <vector>

#include "hatp/gtp/collision.hpp"
#include "hatp/gtp/manipulation.hpp"
#include "hatp/gtp/occupancy.hpp"
#include "hatp/gtp/world.hpp"

namespace hatp::gtp {

// Where the world changed.
struct ChangedRegion {
  std::vector<Eigen::AlignedBox3d> boxes;  // something may be in the way here now
  std::vector<Eigen::AlignedBox3d> freed;  // something may have left (failures may now succeed)
  std::vector<int> objects;                // objects and furniture whose pose or hold changed
  std::vector<int> agents;                 // agents whose base or joints changed
  bool empty() const { return boxes.empty() && freed.empty() && objects.empty() && agents.empty(); }
  void merge(const ChangedRegion& other);
  static ChangedRegion fromOccupancy(const OccupancyChange& change);
  nlohmann::json toJson(const GeometricWorld& world) const;
};

// What changed between `before` and the world's state now: the bodies of every agent and object
// that differ, their bounds before and after (both in `boxes` and `freed`). The world is left
// as it is now.
ChangedRegion changedSince(GeometricWorld& world, const GeometricSnapshot& before);

// Where a solution's bodies go, as boxes: one per base path segment (the agent's footprint
// swept along it), per arm motion (every link of the agent and what it holds, sampled along the
// motion), per placed or shown object.
struct SweptVolume {
  std::vector<Eigen::AlignedBox3d> boxes;
  Eigen::AlignedBox3d bounds;  // of all of them
  bool meets(const Eigen::AlignedBox3d& box) const;
  bool meets(const std::vector<Eigen::AlignedBox3d>& boxes) const;
};

// One stored geometric solution of a plan action.
struct StoredSolution {
  size_t action = 0;         // the action's index in the plan
  std::string label;         // "canNavigate(R1, L1, WA)"
  TaskResult task;           // as computed (task.task: "navigate", "pick", ..., "see", "reach")
  std::vector<int> agents;   // the agents named by the query, in argument order
  std::vector<int> objects;  // the objects (and supports' furniture) it names
  // Filled by prepareStoredPlan:
  SweptVolume volume;
  std::vector<std::pair<int, Pose2>> anchorBases;  // the named agents' bases before the step
  std::vector<std::pair<int, Eigen::Isometry3d>> anchorPoses;  // named objects lying somewhere
  std::vector<std::pair<int, int>> anchorHolds;  // named objects held: (object, agent)
};

struct StoredPlan {
  std::vector<StoredSolution> steps;  // in plan order
};

// Computes the steps' volumes and anchors from `from` on, replaying the steps' changes from the
// world as it is (call it in the world the plan starts from); the world is left as it was.
void prepareStoredPlan(GeometricWorld& world, StoredPlan& plan, size_t from = 0);

// A body that breaks a stored solution.
struct Obstacle {
  BodyKind kind = BodyKind::Furniture;
  std::string body;                                 // "desk", "occupancy map", "H1/r_hand"
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // the deepest contact
  double depth = 0;                                 // m
  std::vector<OccupancyMap::Voxel> voxels;          // the occupancy map: the voxels hit (<= 32)
};

struct StepVerdict {
  size_t step = 0;     // in plan.steps
  size_t action = 0;   // in the plan
  std::string part;    // "base path", "reach motion", "placement", "support", "anchor", "see"
  std::string reason;  // "canNavigate(R1, L1, WA): base path at (5.61, 1.52, 0.10) in collision
                       // with the occupancy map (12 voxels, e.g. (5.65, 1.55, 0.45))"
  std::vector<Obstacle> obstacles;
};

struct RecheckReport {
  std::vector<size_t> checked;      // steps re-checked (their volume met the change, or all)
  std::vector<StepVerdict> broken;  // in step order
  size_t skipped = 0;               // steps whose volume the change did not meet
  double seconds = 0;
  bool ok() const { return broken.empty(); }
  nlohmann::json toJson(const StoredPlan& plan) const;
};

struct RecheckOptions {
  size_t from = 0;  // the first step not executed yet
  // By plan action index: actions already executed (a team's plan is executed in partial
  // order, so not always a prefix): their steps are skipped and their changes not replayed
  // (the world has them).
  std::vector<bool> executed = {};
  bool all = false;              // re-check every step whatever the change (replay, restart)
  bool stopAtFirst = false;      // stop at the first broken step
  double pathResolution = 0.02;  // m along base paths
  double armResolution = 0.03;   // rad along arm motions
};

// Re-checks the stored steps from options.from on whose volume meets change.boxes (or that name
// a changed object or agent), each in the world as it will be then; the world is left as it
// was. A step is broken when its base path, an arm motion, a placement (in collision, or with
// nothing under it any more) is in collision, a named agent or object is not where the solution
// expects it, or a check (see, reach) no longer holds.
RecheckReport recheckPlan(GeometricWorld& world, const StoredPlan& plan,
                          const ChangedRegion& change, const RecheckOptions& options = {});

// The obstacles of a collision report (contacts grouped by body; voxels named).
std::vector<Obstacle> obstaclesOf(const CollisionWorld& collision, const CollisionReport& report,
                                  int ignoreAgent = -1);

}  // namespace hatp::gtp
