#pragma once
// Visibility: rays from an agent's eye to sample points of an object, cast against the Bullet
// world (rayTest) and the occupancy map (OctoMap castRay).
#include <Eigen/Geometry>
#include <limits>
#include <nlohmann/json_fwd.hpp>
#include <string>

namespace hatp::gtp {

class GeometricWorld;

struct VisibilityOptions {
  // The object is visible when at least this fraction of its sample rays is clear.
  double minVisibleFraction = 0.2;
  double maxDistance = std::numeric_limits<double>::infinity();  // m from the eye
  // Half-angle of the view cone around the eye link's +x axis; >= pi: the agent can turn its
  // head, so any direction counts.
  double fieldOfView = 3.2;
  bool useOccupancy = true;
};

struct VisibilityResult {
  bool visible = false;
  double fraction = 0;  // of clear rays
  int rays = 0;
  std::string reason;   // when !visible
  std::string blocker;  // the first thing found in the way ("wall", "occupancy map")
  Eigen::Vector3d eye = Eigen::Vector3d::Zero();
  nlohmann::json toJson() const;
};

VisibilityResult canSee(GeometricWorld& world, int viewer, int object,
                        const VisibilityOptions& options = {});

// Whether the segment from the agent's eye to the point is clear (the agent's own links and the
// bodies of `ignoreObject` do not block).
bool lineOfSight(GeometricWorld& world, int viewer, const Eigen::Vector3d& point,
                 int ignoreObject = -1, bool useOccupancy = true, std::string* blocker = nullptr);

}  // namespace hatp::gtp
