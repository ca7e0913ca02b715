#pragma once
// The geometric world: the scene's agents (robot models, joint values, base poses), objects and
// furniture, locations, support surfaces, the shared occupancy map, and the collision world kept
// in step with them. Snapshots restore the geometric state exactly (for backtracking).
//
// Not thread-safe: one planner thread uses a world at a time.
#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "hatp/gtp/collision.hpp"
#include "hatp/gtp/geometry.hpp"
#include "hatp/gtp/kinematics.hpp"
#include "hatp/gtp/occupancy.hpp"
#include "hatp/gtp/scene.hpp"

namespace hatp::gtp {

struct EndEffector {
  std::string name;
  KinematicChain chain;
  double maxOpening = 0.09;  // m, across the tool's y axis; it approaches along +x
};

struct Eye {
  int link = -1;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
};

// One collision element of an agent link in the collision world.
struct LinkBody {
  BodyId body = -1;
  int link = -1;
  Eigen::Isometry3d origin = Eigen::Isometry3d::Identity();  // link -> element
};

struct Agent {
  std::string name;
  std::string kind;  // "robot" or "human"
  std::shared_ptr<const RobotModel> model;
  std::vector<EndEffector> effectors;
  std::optional<Eye> eye;
  Eigen::VectorXd navigationPosture;  // the joints while navigating (arm tucked)
  std::vector<LinkBody> bodies;
  // State.
  Pose2 base;
  Eigen::VectorXd joints;

  int effectorIndex(std::string_view name) const;
};

// An object held by an agent follows one of its links.
struct Hold {
  int agent = -1;
  int link = -1;
  Eigen::Isometry3d linkToObject = Eigen::Isometry3d::Identity();
  bool operator==(const Hold& o) const {
    return agent == o.agent && link == o.link && linkToObject.matrix() == o.linkToObject.matrix();
  }
};

struct Object {
  std::string name;
  bool movable = true;  // false: furniture
  Shape shape;
  BodyId body = -1;
  // State.
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  std::optional<Hold> heldBy;
};

struct Location {
  std::string name;
  std::optional<Pose2> pose;
  Eigen::AlignedBox2d region;  // when !pose
  std::optional<double> theta;
};

// A rectangle on a furniture top, in the furniture's frame, at height z of that frame.
struct Support {
  std::string name;
  int furniture = -1;  // object index
  Eigen::Vector2d min = Eigen::Vector2d::Zero(), max = Eigen::Vector2d::Zero();
  double z = 0;
};

// The geometric state that actions change. Compares and hashes exactly (bit for bit).
struct GeometricSnapshot {
  std::vector<Pose2> bases;
  std::vector<Eigen::VectorXd> joints;
  std::vector<Eigen::Isometry3d> objectPoses;
  std::vector<std::optional<Hold>> holds;
  bool operator==(const GeometricSnapshot& other) const;
  uint64_t hash() const;
};

class GeometricWorld {
 public:
  struct Options {
    CollisionWorld::Options collision;
  };
  // Throws SceneError (with the JSON path) for what the models reject: unknown joints or links,
  // joint values out of limits, URDF that does not parse, unreadable octomap files.
  explicit GeometricWorld(const SceneDesc& scene);
  GeometricWorld(const SceneDesc& scene, Options options);
  ~GeometricWorld();
  GeometricWorld(const GeometricWorld&) = delete;
  GeometricWorld& operator=(const GeometricWorld&) = delete;

  const std::string& name() const { return name_; }
  const std::vector<Agent>& agents() const { return agents_; }
  const std::vector<Object>& objects() const { return objects_; }  // furniture too
  const std::vector<Location>& locations() const { return locations_; }
  const std::vector<Support>& supports() const { return supports_; }
  const Agent& agent(int i) const { return agents_.at(size_t(i)); }
  const Object& object(int i) const { return objects_.at(size_t(i)); }
  // -1 when absent.
  int agentIndex(std::string_view name) const;
  int objectIndex(std::string_view name) const;
  int locationIndex(std::string_view name) const;
  int supportIndex(std::string_view name) const;
  // Throw std::invalid_argument("unknown agent 'X'") when absent.
  int requireAgent(std::string_view name) const;
  int requireObject(std::string_view name) const;
  int requireLocation(std::string_view name) const;

  // The floor area agents navigate in: the scene's bounds, or everything's extent plus 1 m.
  const Eigen::AlignedBox2d& bounds() const { return bounds_; }
  // Where sensed occupancy may be (OccupancyMap::validate...): the floor bounds plus 2 m on
  // every side, from 1 m below the floor to 10 m above it.
  Eigen::AlignedBox3d occupancyLimits() const;

  // State changes; the collision world follows.
  void setBase(int agent, const Pose2& base);
  void setJoints(int agent, const Eigen::VectorXd& q);  // clamped into the limits
  void setJoint(int agent, const std::string& joint, double value);
  void setObjectPose(int object, const Eigen::Isometry3d& pose);
  // The object follows the link from now on, keeping its current relative pose; collisions
  // between it and the link, the link's parent and its descendants are ignored.
  void attach(int object, int agent, int link);
  // The same with a given grasp: the object's pose becomes link pose * linkToObject.
  void attach(int object, int agent, int link, const Eigen::Isometry3d& linkToObject);
  void detach(int object);
  // The links whose collisions with an object held by (agent, link) are ignored: the link, its
  // parent and its descendants (the hand touches what it holds).
  bool nearHoldLink(int agent, int holdLink, int link) const;

  // Derived geometry (world frame, current state).
  Eigen::Isometry3d basePose(int agent) const;
  Eigen::Isometry3d linkPose(int agent, int link) const;
  Eigen::Isometry3d effectorPose(int agent, int effector) const;
  // The chain base's pose, to express IK targets in the chain's frame.
  Eigen::Isometry3d chainBasePose(int agent, int effector) const;
  Eigen::Vector3d eyePosition(int agent) const;  // throws std::invalid_argument without eye
  // Every link's world pose for a base and joint vector.
  void linkPoses(int agent, const Pose2& base, const Eigen::VectorXd& q,
                 std::vector<Eigen::Isometry3d>& out) const;
  // The world poses of the agent's collision bodies, in agent.bodies order.
  void bodyPoses(int agent, const Pose2& base, const Eigen::VectorXd& q,
                 std::vector<Eigen::Isometry3d>& out) const;
  std::vector<BodyId> agentBodies(int agent) const;

  // Collision of an agent in its current state with what the query selects.
  bool agentInCollision(int agent, CollisionReport* report = nullptr,
                        const CollisionQuery& query = {});
  bool objectInCollision(int object, CollisionReport* report = nullptr,
                         const CollisionQuery& query = {});

  CollisionWorld& collision() { return *collision_; }
  const CollisionWorld& collision() const { return *collision_; }
  // The shared occupancy map (every agent's view of the unmodelled world).
  OccupancyMap& occupancy() { return *occupancy_; }
  const OccupancyMap& occupancy() const { return *occupancy_; }
  std::shared_ptr<OccupancyMap> sharedOccupancy() { return occupancy_; }
  // Replaces the map (e.g. loaded from a file); the collision world follows.
  void setOccupancy(std::shared_ptr<OccupancyMap> map);

  GeometricSnapshot snapshot() const;
  // Throws std::invalid_argument when the snapshot is of another world (sizes differ).
  void restore(const GeometricSnapshot& snapshot);

 private:
  void updateAgentBodies(int agent);
  void updateHeldObjects(int agent);
  void updateObjectBody(int object);
  void setHoldCollisions(int object, bool allowed);

  std::string name_;
  std::vector<Agent> agents_;
  std::vector<Object> objects_;
  std::vector<Location> locations_;
  std::vector<Support> supports_;
  Eigen::AlignedBox2d bounds_;
  std::shared_ptr<OccupancyMap> occupancy_;
  std::unique_ptr<CollisionWorld> collision_;
  mutable std::vector<Eigen::Isometry3d> scratch_;
};

// Snapshots pushed before changes and restored on undo: what an hatp::Undoable adapter needs.
// push() returns a token; undo(token) restores the state it saved and forgets it and everything
// pushed after it.
class SnapshotTrail {
 public:
  uint64_t push(const GeometricWorld& world);
  void undo(GeometricWorld& world, uint64_t token);
  size_t size() const { return snapshots_.size(); }
  void clear() { snapshots_.clear(); }

 private:
  std::vector<GeometricSnapshot> snapshots_;
};

}  // namespace hatp::gtp
