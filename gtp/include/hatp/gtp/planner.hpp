#pragma once
// The GTP facade: one shared world and the geometric tasks on it, by entity name. The planner's
// evaluable predicates (canNavigate, canSee, later canPick, canPlace, canGive) will call these.
//
// Implemented: navigate, canSee, reach (IK of an end effector to a world pose), collision checks,
// snapshots. To come: pick, place, give, show, makeAccessible.
#include <filesystem>
#include <memory>
#include <string_view>

#include "hatp/gtp/kinematics.hpp"
#include "hatp/gtp/navigation.hpp"
#include "hatp/gtp/scene.hpp"
#include "hatp/gtp/visibility.hpp"
#include "hatp/gtp/world.hpp"

namespace hatp::gtp {

struct ReachResult {
  IkResult ik;
  Eigen::VectorXd joints;  // the agent's whole joint vector with the solution in it
  bool collisionFree = false;
  std::string reason;
  bool ok() const { return ik.ok && collisionFree; }
};

class GeometricPlanner {
 public:
  explicit GeometricPlanner(const SceneDesc& scene);
  static std::unique_ptr<GeometricPlanner> fromFile(const std::filesystem::path& sceneFile);

  GeometricWorld& world() { return *world_; }
  const GeometricWorld& world() const { return *world_; }

  // Names are the scene's; unknown names throw std::invalid_argument.
  // The goal is a location (base pose or region).
  NavigateResult navigate(std::string_view agent, std::string_view location,
                          const NavigateOptions& options = {});
  NavigateResult navigate(std::string_view agent, const Pose2& goal,
                          const NavigateOptions& options = {});
  // Plans and, on success, moves the agent to the path's end.
  NavigateResult navigateAndApply(std::string_view agent, std::string_view location,
                                  const NavigateOptions& options = {});

  VisibilityResult canSee(std::string_view viewer, std::string_view object,
                          const VisibilityOptions& options = {});

  // IK of an end effector to a world pose, the solution checked for collisions (self and
  // world) by IK's acceptance test. The world is left unchanged.
  ReachResult reach(std::string_view agent, std::string_view effector,
                    const Eigen::Isometry3d& target, IkOptions options = {});

  bool inCollision(std::string_view agent, std::string* why = nullptr);

  GeometricSnapshot snapshot() const { return world_->snapshot(); }
  void restore(const GeometricSnapshot& s) { world_->restore(s); }

 private:
  std::unique_ptr<GeometricWorld> world_;
};

}  // namespace hatp::gtp
