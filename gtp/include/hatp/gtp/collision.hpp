#pragma once
// The collision world: a Bullet btCollisionWorld with furniture, objects, agents' links and the
// occupied voxels of the shared OctoMap (one compound of boxes, rebuilt when the map changes).
//
// A contact counts only when the signed distance is below -penetrationTolerance: Bullet's
// contactTest also reports near misses within the margins. Shapes get a small margin (1 mm by
// default, not Bullet's 4 cm), and agent links can be padded.
#include <Eigen/Geometry>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "hatp/gtp/geometry.hpp"

namespace hatp::gtp {

class OccupancyMap;

using BodyId = int;

enum class BodyKind : uint8_t { Furniture, Object, AgentLink, Occupancy };

struct BodyInfo {
  BodyKind kind = BodyKind::Furniture;
  int owner = -1;    // agent index (AgentLink) or object index (Object, Furniture)
  int link = -1;     // AgentLink: the model's link index
  std::string name;  // for messages: "table1", "PR2/r_forearm_link", "occupancy map"
};

// What a query checks the given bodies against.
struct CollisionQuery {
  bool furniture = true;
  bool objects = true;
  bool occupancy = true;
  bool otherAgents = true;
  bool self = true;            // links of the same agent (except allowed pairs)
  bool allContacts = false;    // false: stop at the first contact
  int ignoreAgent = -1;        // links of this agent are skipped too (-1: none)
  std::vector<BodyId> ignore;  // these bodies are skipped
};

struct Contact {
  BodyId a = -1, b = -1;
  double distance = 0;  // < 0: penetration depth
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  int voxel = -1;  // b is the occupancy body: the voxel's index (CollisionWorld::voxel)
};

struct CollisionReport {
  std::vector<Contact> contacts;
  bool collides() const { return !contacts.empty(); }
};

class CollisionWorld {
 public:
  struct Options {
    double margin = 0.001;               // Bullet collision margin of every shape
    double penetrationTolerance = 1e-4;  // a contact counts when distance < -tolerance
  };
  CollisionWorld();
  explicit CollisionWorld(Options options);
  ~CollisionWorld();
  CollisionWorld(const CollisionWorld&) = delete;
  CollisionWorld& operator=(const CollisionWorld&) = delete;

  // `padding` grows the shape on every side (boxes and cylinders keep their corners square).
  BodyId addBody(const Shape& shape, const Eigen::Isometry3d& pose, BodyInfo info,
                 double padding = 0);
  // With updateBroadphase false the body's broadphase bounds are not refreshed: only safe for
  // bodies that are queried (as the first argument of check*) but not queried against, until
  // refreshBroadphase(). Navigation uses it for the moving robot.
  void setPose(BodyId body, const Eigen::Isometry3d& pose, bool updateBroadphase = true);
  Eigen::Isometry3d pose(BodyId body) const;
  void refreshBroadphase(BodyId body);
  // A disabled body takes part in no query (a removed or held object, ...).
  void setEnabled(BodyId body, bool enabled);
  bool enabled(BodyId body) const;
  const BodyInfo& info(BodyId body) const;
  size_t bodyCount() const;
  const Options& options() const;

  // The allowed-collision matrix: pairs never reported.
  void allowCollision(BodyId a, BodyId b, bool allowed = true);
  bool collisionAllowed(BodyId a, BodyId b) const;

  // The shared occupancy map (nullptr: none). Its occupied voxels become one body, rebuilt at the
  // next query after the map's version changes.
  void setOccupancy(std::shared_ptr<const OccupancyMap> map);
  void syncOccupancy();
  BodyId occupancyBody() const;      // -1 while the map is empty
  size_t occupancyBoxCount() const;  // boxes in the current compound
  // Voxel i of the current compound (Contact::voxel): centre and edge length.
  std::pair<Eigen::Vector3d, double> voxel(int index) const;
  // The body's axis-aligned bounds in the world (its current pose, margins included).
  Eigen::AlignedBox3d bounds(BodyId body) const;
  double lastOccupancyRebuildSeconds() const;

  // Whether any of `bodies` collides with what the query selects; contacts go to `report`.
  bool check(std::span<const BodyId> bodies, const CollisionQuery& query = {},
             CollisionReport* report = nullptr);
  bool check(BodyId body, const CollisionQuery& query = {}, CollisionReport* report = nullptr) {
    return check(std::span<const BodyId>(&body, 1), query, report);
  }
  // A temporary probe shape (not added to the world), e.g. a candidate placement.
  bool checkShape(const Shape& shape, const Eigen::Isometry3d& pose,
                  const CollisionQuery& query = {}, CollisionReport* report = nullptr);

  struct RayHit {
    BodyId body = -1;
    double fraction = 1;  // of the segment
    Eigen::Vector3d point = Eigen::Vector3d::Zero();
  };
  // The closest body hit on the segment, skipping bodies for which `skip` is true (and the
  // occupancy body unless `withOccupancy`). body == -1: nothing hit.
  RayHit rayCast(const Eigen::Vector3d& from, const Eigen::Vector3d& to,
                 const std::function<bool(BodyId)>& skip = {}, bool withOccupancy = false);

  // "PR2/r_gripper_link with table1 (1.2 cm deep)"
  std::string describe(const Contact& contact) const;
  std::string describe(const CollisionReport& report, size_t maxContacts = 3) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hatp::gtp
