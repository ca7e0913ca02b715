#include "ompl_solve.hpp"

#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/util/Console.h>

#include <algorithm>
#include <mutex>

namespace hatp::gtp::detail {

namespace ob = ompl::base;
namespace og = ompl::geometric;

namespace {

// OMPL seeds every generator from one process-wide seed: reproducible queries need local seeds
// in the sampler (the caller's), the planner and the simplifier.
class SeededRRTConnect : public og::RRTConnect {
 public:
  SeededRRTConnect(const ob::SpaceInformationPtr& si, std::uint_fast32_t seed)
      : og::RRTConnect(si) {
    rng_.setLocalSeed(seed);
  }
};

class SeededSimplifier : public og::PathSimplifier {
 public:
  SeededSimplifier(const ob::SpaceInformationPtr& si, const ob::GoalPtr& goal,
                   std::uint_fast32_t seed)
      : og::PathSimplifier(si, goal) {
    rng_.setLocalSeed(seed);
  }
};

}  // namespace

void quietOmpl() {
  static std::once_flag once;
  std::call_once(once, [] { ompl::msg::setLogLevel(ompl::msg::LOG_WARN); });
}

OmplSolution solveOmpl(const OmplQuery& query, const std::function<void(const ob::State*)>& take) {
  quietOmpl();
  og::SimpleSetup ss(query.space);
  const ob::SpaceInformationPtr si = ss.getSpaceInformation();
  ss.setStateValidityChecker(
      [&](const ob::State* s) { return si->satisfiesBounds(s) && query.valid(s); });
  si->setStateValidityCheckingResolution(
      std::clamp(query.resolution / query.space->getMaximumExtent(), 1e-5, 0.5));
  query.setStartAndGoal(ss);
  ss.setPlanner(std::make_shared<SeededRRTConnect>(si, query.plannerSeed));
  ss.setup();
  OmplSolution out;
  // Not ss.solve(seconds): from 1 s on, OMPL checks the clock in a thread that sleeps up to
  // 10 ms before it can be joined, which then dominates short queries.
  out.status = ss.solve(ob::timedPlannerTerminationCondition(query.timeLimit));
  out.solved = Clock::now();
  if (out.status != ob::PlannerStatus::EXACT_SOLUTION) return out;
  og::PathGeometric& path = ss.getSolutionPath();
  if (query.simplifyTimeLimit > 0) {
    // Not SimpleSetup::simplifySolution: its B-spline smoothing and better-goal search cost 5 to
    // 20 times the planning of a navigation query, and its time limit makes the result depend
    // on the clock.
    auto t = Clock::now();
    SeededSimplifier simplifier(si, ss.getProblemDefinition()->getGoal(), query.simplifierSeed);
    auto more = [&] { return since(t) < query.simplifyTimeLimit; };
    simplifier.reduceVertices(path);
    if (more()) simplifier.shortcutPath(path);
    if (more()) simplifier.reduceVertices(path);
    if (query.collapseCloseVertices && more()) simplifier.collapseCloseVertices(path);
    out.simplifySeconds = since(t);
  }
  for (size_t i = 0; i < path.getStateCount(); ++i) take(path.getState(i));
  return out;
}

}  // namespace hatp::gtp::detail
