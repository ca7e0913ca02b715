#include "hatp/gtp/planner.hpp"

#include <stdexcept>

namespace hatp::gtp {

GeometricPlanner::GeometricPlanner(const SceneDesc& scene)
    : world_(std::make_unique<GeometricWorld>(scene)) {}

std::unique_ptr<GeometricPlanner> GeometricPlanner::fromFile(const std::filesystem::path& file) {
  return std::make_unique<GeometricPlanner>(loadSceneFile(file));
}

NavigateResult GeometricPlanner::navigate(std::string_view agent, std::string_view location,
                                          const NavigateOptions& options) {
  return navigateTo(*world_, world_->requireAgent(agent), world_->requireLocation(location),
                    options);
}

NavigateResult GeometricPlanner::navigate(std::string_view agent, const Pose2& goal,
                                          const NavigateOptions& options) {
  return gtp::navigate(*world_, world_->requireAgent(agent), goal, options);
}

NavigateResult GeometricPlanner::navigateAndApply(std::string_view agent, std::string_view location,
                                                  const NavigateOptions& options) {
  NavigateResult r = navigate(agent, location, options);
  if (r.ok && !r.path.empty()) world_->setBase(world_->requireAgent(agent), r.path.back());
  return r;
}

VisibilityResult GeometricPlanner::canSee(std::string_view viewer, std::string_view object,
                                          const VisibilityOptions& options) {
  return gtp::canSee(*world_, world_->requireAgent(viewer), world_->requireObject(object), options);
}

ReachResult GeometricPlanner::reach(std::string_view agentName, std::string_view effectorName,
                                    const Eigen::Isometry3d& target, IkOptions options) {
  const int agent = world_->requireAgent(agentName);
  const Agent& a = world_->agent(agent);
  const int effector = a.effectorIndex(effectorName);
  if (effector < 0)
    throw std::invalid_argument("agent '" + a.name + "' has no end effector '" +
                                std::string(effectorName) + "'");
  const KinematicChain& chain = a.effectors[size_t(effector)].chain;
  const Eigen::Isometry3d local = world_->chainBasePose(agent, effector).inverse() * target;
  const Eigen::VectorXd saved = a.joints;
  ReachResult r;
  Eigen::VectorXd full = saved;
  auto userAccept = options.accept;
  bool collided = false;
  std::string why;
  options.accept = [&](const Eigen::VectorXd& q) {
    if (userAccept && !userAccept(q)) return false;
    chain.insert(q, full);
    world_->setJoints(agent, full);
    CollisionReport report;
    bool hit = world_->agentInCollision(agent, &report);
    if (hit) {
      collided = true;
      why = world_->collision().describe(report);
    }
    return !hit;
  };
  r.ik = solveIk(chain, local, chain.extract(saved), options);
  world_->setJoints(agent, saved);
  r.collisionFree = r.ik.ok;
  r.joints = saved;
  chain.insert(r.ik.q, r.joints);
  if (!r.ik.ok)
    r.reason = r.ik.reason + (collided ? " (last solution in collision: " + why + ")" : "");
  return r;
}

bool GeometricPlanner::inCollision(std::string_view agent, std::string* why) {
  CollisionReport report;
  bool hit = world_->agentInCollision(world_->requireAgent(agent), &report);
  if (why) *why = hit ? world_->collision().describe(report) : "";
  return hit;
}

}  // namespace hatp::gtp
