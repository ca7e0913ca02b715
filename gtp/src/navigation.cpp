#include "hatp/gtp/navigation.hpp"

#include <ompl/base/goals/GoalStates.h>
#include <ompl/base/spaces/SE2StateSpace.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/SimpleSetup.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/util/Console.h>

#include <chrono>
#include <cmath>
#include <mutex>
#include <nlohmann/json.hpp>
#include <numbers>

#include "hatp/gtp/world.hpp"

namespace hatp::gtp {

namespace ob = ompl::base;
namespace og = ompl::geometric;

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

std::uint_fast32_t localSeed(uint32_t seed, uint32_t salt) {
  uint32_t s = seed * 2654435761u + salt;
  return s ? s : 1;
}

// OMPL seeds its generators from one process-wide generator: per-query reproducibility needs
// the sampler, the planner and the simplifier seeded locally.
class SeededSE2Sampler : public ob::StateSampler {
 public:
  SeededSE2Sampler(const ob::StateSpace* space, uint32_t seed) : ob::StateSampler(space) {
    rng_.setLocalSeed(localSeed(seed, 1));
  }
  void sampleUniform(ob::State* state) override {
    const auto& b = space_->as<ob::SE2StateSpace>()->getBounds();
    auto* s = state->as<ob::SE2StateSpace::StateType>();
    s->setX(rng_.uniformReal(b.low[0], b.high[0]));
    s->setY(rng_.uniformReal(b.low[1], b.high[1]));
    s->setYaw(rng_.uniformReal(-std::numbers::pi, std::numbers::pi));
  }
  void sampleUniformNear(ob::State* state, const ob::State* near, double distance) override {
    const auto& b = space_->as<ob::SE2StateSpace>()->getBounds();
    auto* s = state->as<ob::SE2StateSpace::StateType>();
    auto* n = near->as<ob::SE2StateSpace::StateType>();
    s->setX(std::clamp(n->getX() + rng_.uniformReal(-distance, distance), b.low[0], b.high[0]));
    s->setY(std::clamp(n->getY() + rng_.uniformReal(-distance, distance), b.low[1], b.high[1]));
    s->setYaw(wrapAngle(n->getYaw() + rng_.uniformReal(-distance, distance)));
  }
  void sampleGaussian(ob::State* state, const ob::State* mean, double stdDev) override {
    const auto& b = space_->as<ob::SE2StateSpace>()->getBounds();
    auto* s = state->as<ob::SE2StateSpace::StateType>();
    auto* m = mean->as<ob::SE2StateSpace::StateType>();
    s->setX(std::clamp(m->getX() + rng_.gaussian(0, stdDev), b.low[0], b.high[0]));
    s->setY(std::clamp(m->getY() + rng_.gaussian(0, stdDev), b.low[1], b.high[1]));
    s->setYaw(wrapAngle(m->getYaw() + rng_.gaussian(0, stdDev)));
  }
};

class SeededRRTConnect : public og::RRTConnect {
 public:
  SeededRRTConnect(const ob::SpaceInformationPtr& si, uint32_t seed) : og::RRTConnect(si) {
    rng_.setLocalSeed(localSeed(seed, 2));
  }
};

class SeededSimplifier : public og::PathSimplifier {
 public:
  SeededSimplifier(const ob::SpaceInformationPtr& si, const ob::GoalPtr& goal, uint32_t seed)
      : og::PathSimplifier(si, goal) {
    rng_.setLocalSeed(localSeed(seed, 3));
  }
};

void quietOmpl() {
  static std::once_flag once;
  std::call_once(once, [] { ompl::msg::setLogLevel(ompl::msg::LOG_WARN); });
}

// Moves the agent's bodies (and what it holds) to candidate base poses in a fixed posture, and
// puts them back when done.
class BaseChecker {
 public:
  BaseChecker(GeometricWorld& world, int agent, bool usePosture) : collision_(world.collision()) {
    const Agent& a = world.agent(agent);
    const Eigen::VectorXd& q = usePosture ? a.navigationPosture : a.joints;
    const Pose2 origin{0, 0, 0};
    std::vector<Eigen::Isometry3d> poses, links;
    world.bodyPoses(agent, origin, q, poses);
    world.linkPoses(agent, origin, q, links);
    for (size_t i = 0; i < a.bodies.size(); ++i) {
      bodies_.push_back(a.bodies[i].body);
      relative_.push_back(poses[i]);
    }
    for (const auto& o : world.objects()) {
      if (!o.heldBy || o.heldBy->agent != agent) continue;
      bodies_.push_back(o.body);
      relative_.push_back(links[size_t(o.heldBy->link)] * o.heldBy->linkToObject);
    }
    for (BodyId b : bodies_) saved_.push_back(collision_.pose(b));
    query_.self = false;  // the posture is fixed: no self-collision to look for
    query_.ignoreAgent = agent;
  }
  ~BaseChecker() {
    for (size_t i = 0; i < bodies_.size(); ++i) collision_.setPose(bodies_[i], saved_[i], true);
  }
  bool valid(const Pose2& base, CollisionReport* report = nullptr) {
    ++checks;
    const Eigen::Isometry3d b = base.toIsometry();
    for (size_t i = 0; i < bodies_.size(); ++i)
      collision_.setPose(bodies_[i], b * relative_[i], /*updateBroadphase=*/false);
    return !collision_.check(bodies_, query_, report);
  }
  std::string why(const Pose2& base) {
    CollisionReport r;
    if (valid(base, &r)) return "";
    return collision_.describe(r);
  }
  size_t checks = 0;

 private:
  CollisionWorld& collision_;
  std::vector<BodyId> bodies_;
  std::vector<Eigen::Isometry3d> relative_, saved_;
  CollisionQuery query_;
};

std::string str(const Pose2& p) {
  char b[96];
  std::snprintf(b, sizeof b, "(%.2f, %.2f, %.2f)", p.x, p.y, p.theta);
  return b;
}

}  // namespace

nlohmann::json NavigateResult::toJson() const {
  nlohmann::json j;
  j["ok"] = ok;
  if (!ok) j["reason"] = reason;
  nlohmann::json p = nlohmann::json::array();
  for (const auto& s : path) p.push_back({s.x, s.y, s.theta});
  j["path"] = p;
  j["length"] = length;
  j["planning_ms"] = planningSeconds * 1000;
  j["simplify_ms"] = simplifySeconds * 1000;
  j["checks"] = checks;
  return j;
}

bool baseValid(GeometricWorld& world, int agent, const Pose2& base, std::string* why,
               bool usePosture) {
  BaseChecker checker(world, agent, usePosture);
  if (why) {
    *why = checker.why(base);
    return why->empty();
  }
  return checker.valid(base);
}

NavigateResult navigate(GeometricWorld& world, int agent, const Pose2& goal,
                        const NavigateOptions& options) {
  return navigate(world, agent, std::vector<Pose2>{goal}, options);
}

NavigateResult navigate(GeometricWorld& world, int agent, const std::vector<Pose2>& goals,
                        const NavigateOptions& options) {
  quietOmpl();
  const auto start = Clock::now();
  NavigateResult result;
  const Agent& a = world.agent(agent);
  world.collision().syncOccupancy();
  BaseChecker checker(world, agent, options.usePosture);
  const Eigen::AlignedBox2d& bounds = world.bounds();
  auto finish = [&](std::string reason) {
    result.ok = false;
    result.reason = std::move(reason);
    result.checks = checker.checks;
    result.planningSeconds = since(start);
    return result;
  };

  if (goals.empty()) return finish("no goal");
  if (!bounds.contains(Eigen::Vector2d(a.base.x, a.base.y)))
    return finish("start " + str(a.base) + " outside the navigation bounds");
  if (std::string why = checker.why(a.base); !why.empty())
    return finish("start " + str(a.base) + " in collision: " + why);
  std::vector<Pose2> validGoals;
  std::string goalWhy;
  for (const auto& g : goals) {
    if (!bounds.contains(Eigen::Vector2d(g.x, g.y))) {
      goalWhy = "goal " + str(g) + " outside the navigation bounds";
      continue;
    }
    if (std::string why = checker.why(g); !why.empty()) {
      goalWhy = "goal " + str(g) + " in collision: " + why;
      continue;
    }
    validGoals.push_back(g);
  }
  if (validGoals.empty()) return finish(goalWhy);

  auto space = std::make_shared<ob::SE2StateSpace>();
  ob::RealVectorBounds rb(2);
  rb.setLow(0, bounds.min().x());
  rb.setLow(1, bounds.min().y());
  rb.setHigh(0, bounds.max().x());
  rb.setHigh(1, bounds.max().y());
  space->setBounds(rb);
  const uint32_t seed = options.seed;
  space->setStateSamplerAllocator([seed](const ob::StateSpace* s) -> ob::StateSamplerPtr {
    return std::make_shared<SeededSE2Sampler>(s, seed);
  });
  og::SimpleSetup ss(space);
  ob::SpaceInformationPtr si = ss.getSpaceInformation();
  ss.setStateValidityChecker([&](const ob::State* s) {
    auto* se2 = s->as<ob::SE2StateSpace::StateType>();
    return si->satisfiesBounds(s) && checker.valid(Pose2{se2->getX(), se2->getY(), se2->getYaw()});
  });
  si->setStateValidityCheckingResolution(
      std::clamp(options.resolution / space->getMaximumExtent(), 1e-5, 0.5));

  ob::ScopedState<ob::SE2StateSpace> s0(space);
  s0->setXY(a.base.x, a.base.y);
  s0->setYaw(a.base.theta);
  ss.setStartState(s0);
  auto goalStates = std::make_shared<ob::GoalStates>(si);
  for (const auto& g : validGoals) {
    ob::ScopedState<ob::SE2StateSpace> gs(space);
    gs->setXY(g.x, g.y);
    gs->setYaw(wrapAngle(g.theta));
    goalStates->addState(gs);
  }
  ss.setGoal(goalStates);
  ss.setPlanner(std::make_shared<SeededRRTConnect>(si, seed));
  ss.setup();

  // Not ss.solve(seconds): from 1 s on, OMPL checks the clock in a thread that sleeps up to
  // 10 ms before it can be joined, which then dominates short queries.
  ob::PlannerStatus status = ss.solve(ob::timedPlannerTerminationCondition(options.timeLimit));
  result.planningSeconds = since(start);
  if (status != ob::PlannerStatus::EXACT_SOLUTION) {
    std::string r =
        status == ob::PlannerStatus::TIMEOUT || status == ob::PlannerStatus::APPROXIMATE_SOLUTION
            ? "no collision-free path found in " + std::to_string(int(options.timeLimit * 1000)) +
                  " ms (the goal may be enclosed)"
            : std::string("planner failed: ") + status.asString();
    result = finish(r);
    return result;
  }
  og::PathGeometric& path = ss.getSolutionPath();
  if (options.simplifyTimeLimit > 0) {
    // Not SimpleSetup::simplifySolution: its B-spline smoothing and better-goal search cost 5 to
    // 20 times the planning here, and its time limit makes the result depend on the clock. A
    // fixed sequence of shortcuts, with the time limit checked between steps only.
    auto t = Clock::now();
    SeededSimplifier simplifier(si, goalStates, seed);
    auto more = [&] { return since(t) < options.simplifyTimeLimit; };
    simplifier.reduceVertices(path);
    if (more()) simplifier.shortcutPath(path);
    if (more()) simplifier.reduceVertices(path);
    if (more()) simplifier.collapseCloseVertices(path);
    result.simplifySeconds = since(t);
  }
  for (size_t i = 0; i < path.getStateCount(); ++i) {
    auto* s = path.getState(i)->as<ob::SE2StateSpace::StateType>();
    result.path.push_back({s->getX(), s->getY(), s->getYaw()});
  }
  for (size_t i = 1; i < result.path.size(); ++i)
    result.length += std::hypot(result.path[i].x - result.path[i - 1].x,
                                result.path[i].y - result.path[i - 1].y);
  result.ok = true;
  result.checks = checker.checks;
  return result;
}

NavigateResult navigateTo(GeometricWorld& world, int agent, int location,
                          const NavigateOptions& options) {
  const Location& loc = world.locations().at(size_t(location));
  if (loc.pose) return navigate(world, agent, *loc.pose, options);
  // A region: sample collision-free base poses in it as goal states.
  Rng rng(options.seed * 7919ull + 17);
  std::vector<Pose2> goals;
  std::string why;
  const int wanted = std::max(1, options.goalSamples);
  for (int tries = 0; tries < wanted * 40 && int(goals.size()) < wanted; ++tries) {
    Pose2 p{rng.uniform(loc.region.min().x(), loc.region.max().x()),
            rng.uniform(loc.region.min().y(), loc.region.max().y()),
            loc.theta ? *loc.theta : rng.uniform(-std::numbers::pi, std::numbers::pi)};
    if (baseValid(world, agent, p, &why, options.usePosture)) goals.push_back(p);
  }
  if (goals.empty()) {
    NavigateResult r;
    r.reason = "no collision-free base pose found in region '" + loc.name + "' (e.g. " + why + ")";
    return r;
  }
  return navigate(world, agent, goals, options);
}

}  // namespace hatp::gtp
