#include "hatp/gtp/motion.hpp"

#include <ompl/base/spaces/RealVectorStateSpace.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>

#include "hatp/gtp/world.hpp"
#include "ompl_solve.hpp"

namespace hatp::gtp {

namespace ob = ompl::base;
namespace og = ompl::geometric;

namespace {

using detail::Clock;
using detail::since;

std::uint_fast32_t localSeed(uint32_t seed, uint32_t salt) {
  uint32_t s = seed * 2654435761u + salt * 40503u + 7;
  return s ? s : 1;
}

// OMPL seeds every generator from one process-wide seed; reproducible queries need local seeds
// in the sampler, the planner and the simplifier (ompl_solve.cpp).
class SeededSampler : public ob::RealVectorStateSampler {
 public:
  SeededSampler(const ob::StateSpace* space, uint32_t seed) : ob::RealVectorStateSampler(space) {
    rng_.setLocalSeed(localSeed(seed, 11));
  }
};

// Moves one chain of an agent (the world's own state change, so every body's broadphase entry
// follows and self-collisions are found) and puts the joints back when done.
class ArmChecker {
 public:
  ArmChecker(GeometricWorld& world, int agent, int effector, int ignoreObject)
      : world_(world),
        agent_(agent),
        chain_(world.agent(agent).effectors.at(size_t(effector)).chain) {
    const Agent& a = world.agent(agent);
    saved_ = a.joints;
    full_ = a.joints;
    const int tip = chain_.tipLink();
    const bool human = a.kind == "human";
    // Only the links the chain moves are checked: the others stay where they are (the moving
    // ones are still checked against them, as self-collisions).
    std::vector<bool> moving(a.model->links().size(), false);
    for (const JointInfo& j : a.model->joints()) {
      if (j.childLink < 0 || j.parentLink < 0) continue;
      const bool own =
          j.variable >= 0 && std::find(chain_.variables().begin(), chain_.variables().end(),
                                       j.variable) != chain_.variables().end();
      moving[size_t(j.childLink)] = moving[size_t(j.parentLink)] || own;
    }
    for (const auto& b : a.bodies) {
      if (!moving[size_t(b.link)]) continue;
      if (ignoreObject >= 0 && human && b.link == tip)
        tip_.push_back(b.body);
      else if (ignoreObject >= 0 && world.nearHoldLink(agent, tip, b.link))
        hand_.push_back(b.body);
      else
        arm_.push_back(b.body);
    }
    for (const auto& o : world.objects())
      if (o.heldBy && o.heldBy->agent == agent) arm_.push_back(o.body);
    if (ignoreObject >= 0) {
      handQuery_.ignore.push_back(world.object(ignoreObject).body);
      // The shipped human hand is a rigid box on a wristless arm: while it grasps, it is checked
      // against other agents only (a real hand would bend around the support).
      tipQuery_.furniture = false;
      tipQuery_.objects = false;
      tipQuery_.occupancy = false;
    }
  }
  ~ArmChecker() { world_.setJoints(agent_, saved_); }
  ArmChecker(const ArmChecker&) = delete;
  ArmChecker& operator=(const ArmChecker&) = delete;

  bool valid(const Eigen::VectorXd& chainQ, std::string* why = nullptr) {
    ++checks;
    chain_.insert(chainQ, full_);
    world_.setJoints(agent_, full_);
    CollisionReport report;
    CollisionReport* r = why ? &report : nullptr;
    bool hit = world_.collision().check(arm_, query_, r) ||
               (!hand_.empty() && world_.collision().check(hand_, handQuery_, r)) ||
               (!tip_.empty() && world_.collision().check(tip_, tipQuery_, r));
    if (hit && why) *why = world_.collision().describe(report);
    return !hit;
  }
  // Every contact of the state (for reports of what broke a stored motion).
  bool validAll(const Eigen::VectorXd& chainQ, CollisionReport& report) {
    ++checks;
    chain_.insert(chainQ, full_);
    world_.setJoints(agent_, full_);
    CollisionQuery q = query_, h = handQuery_, t = tipQuery_;
    q.allContacts = h.allContacts = t.allContacts = true;
    bool hit = world_.collision().check(arm_, q, &report);
    if (!hand_.empty()) hit = world_.collision().check(hand_, h, &report) || hit;
    if (!tip_.empty()) hit = world_.collision().check(tip_, t, &report) || hit;
    return !hit;
  }
  size_t checks = 0;

 private:
  GeometricWorld& world_;
  int agent_;
  const KinematicChain& chain_;
  Eigen::VectorXd saved_, full_;
  std::vector<BodyId> arm_, hand_, tip_;
  CollisionQuery query_, handQuery_, tipQuery_;
};

double jointDistance(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return (a - b).cwiseAbs().maxCoeff();
}

bool segmentValid(ArmChecker& checker, const Eigen::VectorXd& a, const Eigen::VectorXd& b,
                  double resolution, std::string* why) {
  const int steps = std::max(1, int(std::ceil(jointDistance(a, b) / resolution)));
  // The end first: most failures are at the goal.
  if (!checker.valid(b, why)) return false;
  for (int i = 0; i < steps; ++i) {
    const double t = double(i) / steps;
    if (!checker.valid(a + t * (b - a), why)) return false;
  }
  return true;
}

}  // namespace

nlohmann::json ArmPath::toJson(const GeometricWorld& world) const {
  nlohmann::json j;
  const Agent& a = world.agent(agent);
  const KinematicChain& chain = a.effectors.at(size_t(effector)).chain;
  j["agent"] = a.name;
  j["effector"] = a.effectors[size_t(effector)].name;
  j["label"] = label;
  nlohmann::json names = nlohmann::json::array();
  for (int v : chain.variables()) names.push_back(a.model->variableJoint(v).name);
  j["joints"] = names;
  nlohmann::json w = nlohmann::json::array();
  for (const auto& q : waypoints) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index i = 0; i < q.size(); ++i) row.push_back(std::round(q[i] * 1e6) / 1e6);
    w.push_back(row);
  }
  j["waypoints"] = w;
  j["planned"] = planned;
  return j;
}

Eigen::VectorXd chainJoints(const GeometricWorld& world, int agent, int effector) {
  const Agent& a = world.agent(agent);
  return a.effectors.at(size_t(effector)).chain.extract(a.joints);
}

bool armStateValid(GeometricWorld& world, int agent, int effector, const Eigen::VectorXd& chainQ,
                   int ignoreObject, std::string* why) {
  ArmChecker checker(world, agent, effector, ignoreObject);
  return checker.valid(chainQ, why);
}

bool armSegmentValid(GeometricWorld& world, int agent, int effector, const Eigen::VectorXd& a,
                     const Eigen::VectorXd& b, double resolution, int ignoreObject,
                     std::string* why, size_t* checks) {
  ArmChecker checker(world, agent, effector, ignoreObject);
  bool ok = segmentValid(checker, a, b, resolution, why);
  if (checks) *checks += checker.checks;
  return ok;
}

bool armPathValid(GeometricWorld& world, const ArmPath& path, double resolution,
                  CollisionReport* report) {
  if (path.waypoints.empty()) return true;
  ArmChecker checker(world, path.agent, path.effector, path.ignoreObject);
  auto state = [&](const Eigen::VectorXd& q) {
    if (checker.valid(q)) return true;
    if (report) checker.validAll(q, *report);
    return false;
  };
  if (!state(path.waypoints.front())) return false;
  for (size_t i = 1; i < path.waypoints.size(); ++i) {
    const Eigen::VectorXd& a = path.waypoints[i - 1];
    const Eigen::VectorXd& b = path.waypoints[i];
    const int steps = std::max(1, int(std::ceil(jointDistance(a, b) / resolution)));
    for (int k = 1; k <= steps; ++k)
      if (!state(a + (double(k) / steps) * (b - a))) return false;
  }
  return true;
}

ArmMotionResult planArmMotion(GeometricWorld& world, int agent, int effector,
                              const Eigen::VectorXd& goal, const ArmMotionOptions& options) {
  return planArmMotion(world, agent, effector, chainJoints(world, agent, effector), goal, options);
}

ArmMotionResult planArmMotion(GeometricWorld& world, int agent, int effector,
                              const Eigen::VectorXd& start, const Eigen::VectorXd& goal,
                              const ArmMotionOptions& options) {
  const auto t0 = Clock::now();
  ArmMotionResult result;
  result.path.agent = agent;
  result.path.effector = effector;
  const KinematicChain& chain = world.agent(agent).effectors.at(size_t(effector)).chain;
  const size_t dof = chain.dof();
  world.collision().syncOccupancy();
  ArmChecker checker(world, agent, effector, -1);
  auto finish = [&](std::string reason) {
    result.ok = false;
    result.reason = std::move(reason);
    result.checks = checker.checks;
    result.seconds = since(t0);
    return result;
  };
  if (size_t(start.size()) != dof || size_t(goal.size()) != dof)
    return finish("joint vectors of the wrong size");
  std::string why;
  if (!checker.valid(start, &why)) return finish("start configuration in collision: " + why);
  if (!checker.valid(goal, &why)) return finish("goal configuration in collision: " + why);
  if (options.tryDirect && segmentValid(checker, start, goal, options.resolution, nullptr)) {
    result.ok = true;
    result.path.waypoints = {start, goal};
    result.checks = checker.checks;
    result.seconds = since(t0);
    return result;
  }

  auto space = std::make_shared<ob::RealVectorStateSpace>(dof);
  ob::RealVectorBounds bounds{unsigned(dof)};
  for (size_t i = 0; i < dof; ++i) {
    // Continuous joints wrap; the planner sees them within one turn (IK returns them so).
    bounds.setLow(unsigned(i), chain.lower()[Eigen::Index(i)]);
    bounds.setHigh(unsigned(i), chain.upper()[Eigen::Index(i)]);
  }
  space->setBounds(bounds);
  const uint32_t seed = options.seed;
  space->setStateSamplerAllocator([seed](const ob::StateSpace* s) -> ob::StateSamplerPtr {
    return std::make_shared<SeededSampler>(s, seed);
  });
  auto read = [dof](const ob::State* s, Eigen::VectorXd& v) {
    const auto* rv = s->as<ob::RealVectorStateSpace::StateType>();
    for (size_t i = 0; i < dof; ++i) v[Eigen::Index(i)] = rv->values[i];
  };
  auto toState = [&](const Eigen::VectorXd& v) {
    ob::ScopedState<> st(space);
    for (size_t i = 0; i < dof; ++i)
      st[i] = std::clamp(v[Eigen::Index(i)], bounds.low[i], bounds.high[i]);
    return st;
  };
  detail::OmplQuery query;
  query.space = space;
  Eigen::VectorXd q(dof);
  query.valid = [&](const ob::State* s) {
    read(s, q);
    return checker.valid(q);
  };
  query.setStartAndGoal = [&](og::SimpleSetup& ss) {
    ss.setStartAndGoalStates(toState(start), toState(goal));
  };
  query.resolution = options.resolution;
  query.timeLimit = options.timeLimit;
  query.simplifyTimeLimit = options.simplifyTimeLimit;
  query.plannerSeed = localSeed(seed, 12);
  query.simplifierSeed = localSeed(seed, 13);
  const detail::OmplSolution solution = detail::solveOmpl(query, [&](const ob::State* s) {
    Eigen::VectorXd w(dof);
    read(s, w);
    result.path.waypoints.push_back(w);
  });
  if (solution.status != ob::PlannerStatus::EXACT_SOLUTION)
    return finish("no collision-free arm motion found in " +
                  std::to_string(int(options.timeLimit * 1000)) + " ms");
  result.path.planned = true;
  result.ok = true;
  result.checks = checker.checks;
  result.seconds = since(t0);
  return result;
}

}  // namespace hatp::gtp
