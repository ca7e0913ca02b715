#pragma once
// The OMPL query the arm motions (joint space) and navigation (SE(2)) share: a fresh
// SimpleSetup on the caller's state space, its validity checker within the bounds, a seeded
// RRTConnect solved under a time limit (a termination condition, not solve(seconds)), then a
// fixed sequence of seeded shortcuts with the time limit checked between steps. Private to the
// GTP library: OMPL is not in its public headers.
#include <ompl/base/PlannerStatus.h>
#include <ompl/base/State.h>
#include <ompl/base/StateSpace.h>
#include <ompl/geometric/SimpleSetup.h>

#include <chrono>
#include <cstdint>
#include <functional>

namespace hatp::gtp::detail {

using Clock = std::chrono::steady_clock;
inline double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

struct OmplQuery {
  // With its bounds and its seeded state sampler allocator set.
  ompl::base::StateSpacePtr space;
  // Whether a state within the bounds is valid (the bounds are checked first).
  std::function<bool(const ompl::base::State*)> valid;
  // Sets the start and the goal (called once the validity checker is set).
  std::function<void(ompl::geometric::SimpleSetup&)> setStartAndGoal;
  double resolution = 0.03;            // in the space's distance: between checked states
  double timeLimit = 0.5;              // s, for RRTConnect
  double simplifyTimeLimit = 0;        // s; 0: no simplification
  bool collapseCloseVertices = false;  // a last simplification step
  std::uint_fast32_t plannerSeed = 1, simplifierSeed = 1;  // local seeds
};

struct OmplSolution {
  ompl::base::PlannerStatus status;
  Clock::time_point solved;  // when the planner returned
  double simplifySeconds = 0;
};

// OMPL's own messages below warnings, once per process.
void quietOmpl();

// Plans; on an exact solution simplifies the path and hands its states, in order, to `take`.
OmplSolution solveOmpl(const OmplQuery& query,
                       const std::function<void(const ompl::base::State*)>& take);

}  // namespace hatp::gtp::detail
