#include "hatp/gtp/navigation.hpp"

#include <ompl/base/goals/GoalStates.h>
#include <ompl/base/spaces/SE2StateSpace.h>

#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>
#include <numbers>

#include "hatp/gtp/world.hpp"
#include "ompl_solve.hpp"

namespace hatp::gtp {

namespace ob = ompl::base;
namespace og = ompl::geometric;

namespace {

using detail::Clock;
using detail::since;

std::uint_fast32_t localSeed(uint32_t seed, uint32_t salt) {
  uint32_t s = seed * 2654435761u + salt;
  return s ? s : 1;
}

// OMPL seeds its generators from one process-wide generator: per-query reproducibility needs
// the sampler, the planner and the simplifier (ompl_solve.cpp) seeded locally.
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
  bool valid(const Pose2& base, CollisionReport* report = nullptr, bool allContacts = false) {
    ++checks;
    const Eigen::Isometry3d b = base.toIsometry();
    for (size_t i = 0; i < bodies_.size(); ++i)
      collision_.setPose(bodies_[i], b * relative_[i], /*updateBroadphase=*/false);
    if (!allContacts) return !collision_.check(bodies_, query_, report);
    CollisionQuery all = query_;
    all.allContacts = true;
    return !collision_.check(bodies_, all, report);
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

bool basePathValid(GeometricWorld& world, int agent, const std::vector<Pose2>& path,
                   double resolution, CollisionReport* report, Pose2* where, bool usePosture) {
  if (path.empty()) return true;
  world.collision().syncOccupancy();
  BaseChecker checker(world, agent, usePosture);
  auto state = [&](const Pose2& p) {
    if (checker.valid(p)) return true;
    if (report) checker.valid(p, report, /*allContacts=*/true);
    if (where) *where = p;
    return false;
  };
  if (!state(path.front())) return false;
  for (size_t i = 1; i < path.size(); ++i) {
    const Pose2& a = path[i - 1];
    const Pose2& b = path[i];
    const double turn = wrapAngle(b.theta - a.theta);
    const int steps =
        std::max(1, int(std::ceil(std::max(std::hypot(b.x - a.x, b.y - a.y) / resolution,
                                           std::abs(turn) / 0.05))));
    for (int k = 1; k <= steps; ++k) {
      const double t = double(k) / steps;
      if (!state({a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), wrapAngle(a.theta + t * turn)}))
        return false;
    }
  }
  return true;
}

NavigateResult navigate(GeometricWorld& world, int agent, const Pose2& goal,
                        const NavigateOptions& options) {
  return navigate(world, agent, std::vector<Pose2>{goal}, options);
}

NavigateResult navigate(GeometricWorld& world, int agent, const std::vector<Pose2>& goals,
                        const NavigateOptions& options) {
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
  auto pose = [](const ob::State* s) {
    auto* se2 = s->as<ob::SE2StateSpace::StateType>();
    return Pose2{se2->getX(), se2->getY(), se2->getYaw()};
  };
  detail::OmplQuery query;
  query.space = space;
  query.valid = [&](const ob::State* s) { return checker.valid(pose(s)); };
  query.setStartAndGoal = [&](og::SimpleSetup& ss) {
    ob::ScopedState<ob::SE2StateSpace> s0(space);
    s0->setXY(a.base.x, a.base.y);
    s0->setYaw(a.base.theta);
    ss.setStartState(s0);
    auto goalStates = std::make_shared<ob::GoalStates>(ss.getSpaceInformation());
    for (const auto& g : validGoals) {
      ob::ScopedState<ob::SE2StateSpace> gs(space);
      gs->setXY(g.x, g.y);
      gs->setYaw(wrapAngle(g.theta));
      goalStates->addState(gs);
    }
    ss.setGoal(goalStates);
  };
  query.resolution = options.resolution;
  query.timeLimit = options.timeLimit;
  query.simplifyTimeLimit = options.simplifyTimeLimit;
  query.collapseCloseVertices = true;
  query.plannerSeed = localSeed(seed, 2);
  query.simplifierSeed = localSeed(seed, 3);
  const detail::OmplSolution solution =
      detail::solveOmpl(query, [&](const ob::State* s) { result.path.push_back(pose(s)); });
  const ob::PlannerStatus status = solution.status;
  result.planningSeconds = std::chrono::duration<double>(solution.solved - start).count();
  if (status != ob::PlannerStatus::EXACT_SOLUTION) {
    std::string r =
        status == ob::PlannerStatus::TIMEOUT || status == ob::PlannerStatus::APPROXIMATE_SOLUTION
            ? "no collision-free path found in " + std::to_string(int(options.timeLimit * 1000)) +
                  " ms (the goal may be enclosed)"
            : std::string("planner failed: ") + status.asString();
    result = finish(r);
    return result;
  }
  result.simplifySeconds = solution.simplifySeconds;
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
