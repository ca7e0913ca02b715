#pragma once
// navigate(agent, goal): a collision-free path of the agent's base in SE(2), found by OMPL's
// RRTConnect and then shortened by OMPL's path simplifier. The agent holds its navigation
// posture (arm tucked) along the way; other agents, furniture, objects and the occupied voxels
// are obstacles. Seeded: the same query in the same world gives the same path.
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "hatp/gtp/geometry.hpp"

namespace hatp::gtp {

class GeometricWorld;
struct CollisionReport;

struct NavigateOptions {
  double timeLimit = 1.0;          // s, for RRTConnect
  double simplifyTimeLimit = 0.1;  // s; 0: no simplification
  uint32_t seed = 1;
  double resolution = 0.02;  // m of base motion between checked states
  int goalSamples = 8;       // region goals: valid base poses sampled as goal states
  bool usePosture = true;    // false: the agent's current joints instead of its posture
};

struct NavigateResult {
  bool ok = false;
  std::string reason;  // when !ok
  std::vector<Pose2> path;
  double length = 0;  // m of xy travel
  double planningSeconds = 0;
  double simplifySeconds = 0;
  size_t checks = 0;  // state validity checks
  nlohmann::json toJson() const;
};

// To one base pose.
NavigateResult navigate(GeometricWorld& world, int agent, const Pose2& goal,
                        const NavigateOptions& options = {});
// To any of several base poses (a location region is sampled into these).
NavigateResult navigate(GeometricWorld& world, int agent, const std::vector<Pose2>& goals,
                        const NavigateOptions& options = {});
// To a named location of the scene.
NavigateResult navigateTo(GeometricWorld& world, int agent, int location,
                          const NavigateOptions& options = {});

// Whether the stored base path is still collision-free for the agent in its navigation posture
// (with what it holds), every `resolution` m (and 0.05 rad of turn) along its segments. On a
// collision, `report` gets every contact of the first colliding state and `where` that state.
bool basePathValid(GeometricWorld& world, int agent, const std::vector<Pose2>& path,
                   double resolution = 0.02, CollisionReport* report = nullptr,
                   Pose2* where = nullptr, bool usePosture = true);

// Whether the agent, at this base pose in its navigation posture, is collision-free.
bool baseValid(GeometricWorld& world, int agent, const Pose2& base, std::string* why = nullptr,
               bool usePosture = true);

}  // namespace hatp::gtp
