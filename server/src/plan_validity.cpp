// Plan validity: the live check of the plan a session executes (replayed on its world and
// beliefs), invalidation, stalls and bounded replanning.
#include <spdlog/spdlog.h>

#include "hatp/beliefs/analysis.hpp"
#include "hatp/eval.hpp"
#include "hatp/planning.hpp"
#include "responses.hpp"
#include "service_state.hpp"
#include "world_json.hpp"

namespace hatp::server {

// effects of the running actions of replaced plans (of every plan for a `candidate` that is to
// replace the current one), and undoes it all through their trails (no
// copies: the check runs after every update, thousands per second in a burst). Why the first
// action that does not apply fails, or empty. The semantics are the planner's: the world for
// every plan; with `beliefAware`, the beliefs of the agents the observability block tracks, by
// its rules (an untracked agent, a robot say, is modelled as seeing the world).
std::string Service::replayPlan(Session& s, const std::string& planId, const json& actions,
                                const std::vector<bool>& done, bool withBeliefs, bool candidate) {
  const Model& m = *s.model;
  std::string why;
  // canNavigate, canGive...: the plan's stored solutions, not true (issue 19).
  if (s.geometry) s.geometry->useStoredAnswers(planId);
  State& world = *s.world;
  std::map<EntityId, State*> all, tracked;
  size_t worldMark = world.mark();
  std::vector<size_t> beliefMarks;
  for (auto& [a, b] : s.beliefs) {
    all[a] = b.get();
    beliefMarks.push_back(b->mark());
  }
  const beliefs::BeliefModel* bm = withBeliefs ? s.observed() : nullptr;
  if (bm)
    for (auto& [agent, belief] : all)
      if (bm->tracked(agent) >= 0) tracked[agent] = belief;
  try {
    assumeRunning(s, world, all, candidate);
  } catch (const EvalError& e) {
    why = std::string("replay error: ") + e.what();
  }
  for (size_t i = 0; i < actions.size() && why.empty(); ++i) {
    if (i < done.size() && done[i]) continue;
    uint32_t actionId;
    std::vector<Value> frame;
    if (!planActionFrame(m, actions[i], actionId, frame)) {
      why = "action " + std::to_string(i) + " is not an action of the domain";
      break;
    }
    const ActionSchema& schema = m.actions[actionId];
    const std::string named = "action " + std::to_string(i) + " (" + schema.name + ")";
    try {
      Evaluator ev(m, world);
      std::vector<Value> f = frame;
      if (!ev.test(schema.precondition, f.data())) {
        why = named + " no longer applicable in the world";
        break;
      }
      if (tracked.empty()) {
        ev.applyEffects(schema.effectsBegin, schema.effectsEnd, f.data());
        continue;
      }
      std::vector<Value> args(frame.begin(), frame.begin() + schema.params.size());
      if (!beliefs::applyObserved(*bm, world, tracked, actionId, args, false)) {
        why = named + " not applicable in the beliefs of " +
              m.entities[frame[schema.agentParams[0]]].name;
        break;
      }
    } catch (const EvalError& e) {
      why = std::string("replay error: ") + e.what();
    }
  }
  world.undoTo(worldMark);
  size_t k = 0;
  for (auto& [a, b] : s.beliefs) b->undoTo(beliefMarks[k++]);
  return why;
}

// The current plan's remaining actions replayed (replayPlan) with the semantics it was made
// with; on the first broken precondition (or a failed action) the plan is invalidated and a
// new version is to be planned from the current world, with the effects of every running
// action assumed.
std::unique_ptr<Service::Invalidation> Service::planCheck(Session& s, const std::string& reason) {
  // While a replacement is being planned, later updates are checked when it arrives.
  if (s.currentPlan.empty() || s.replanPending) return nullptr;
  std::shared_ptr<Job> job;
  {
    std::lock_guard l2(mutex_);
    job = findIn(jobs_, s.currentPlan);
  }
  if (!job || !job->result.contains("actions")) return nullptr;
  std::string why = s.invalid ? reason
                              : replayPlan(s, s.currentPlan, job->result["actions"], s.done,
                                           beliefAware(s.planOptions), false);
  if (why.empty()) return nullptr;
  s.invalid = true;
  return invalidation(s, s.currentPlan, s.goalText, s.planOptions, why);
}

std::vector<SessionGeometry::Running> Service::runningActions(Session& s, bool current) {
  std::vector<SessionGeometry::Running> out;
  eachRunning(s, current, [&](const json& planAction, uint32_t id, std::vector<Value>& frame) {
    const size_t params = s.model->actions[id].params.size();
    out.push_back(
        {s.model.get(), id, std::vector<Value>(frame.begin(), frame.begin() + params), planAction});
  });
  return out;
}

std::string Service::geometricCheck(Session& s, const std::string& planId, const json& actions,
                                    const std::vector<bool>& done, bool candidate, json* report) {
  if (!s.geometry) return "";
  auto broken = s.geometry->recheck(planId, done, runningActions(s, candidate));
  if (!broken) return "";
  if (report) *report = broken->report;
  std::string named = "action " + std::to_string(broken->action);
  if (broken->action < actions.size()) {
    const json& a = actions[broken->action];
    std::string args;
    for (const auto& x : a.value("args", json::array()))
      args += (args.empty() ? "" : ", ") + (x.is_string() ? x.get<std::string>() : x.dump());
    named += " (" + a.value("name", std::string("?")) + "(" + args + "))";
  }
  return named + " is no longer geometrically possible: " + broken->reason;
}

// After the updates of a group are journaled and applied to the geometry (their occupancy
// updates are applied only then): the current plan's stored solutions where something changed.
std::unique_ptr<Service::Invalidation> Service::geometricPlanCheck(Session& s) {
  if (!s.geometry || s.currentPlan.empty() || s.replanPending || s.invalid) return nullptr;
  std::shared_ptr<Job> job;
  {
    std::lock_guard l2(mutex_);
    job = findIn(jobs_, s.currentPlan);
  }
  if (!job || !job->result.contains("actions")) return nullptr;
  json report;
  std::string why =
      geometricCheck(s, s.currentPlan, job->result["actions"], s.done, false, &report);
  if (why.empty()) return nullptr;
  s.invalid = true;
  auto inv = invalidation(s, s.currentPlan, s.goalText, s.planOptions, why);
  inv->geometry = std::move(report);
  return inv;
}

// What replan() needs: the plan given up, its goal and options, and the world to plan from.
std::unique_ptr<Service::Invalidation> Service::invalidation(Session& s, const std::string& planId,
                                                             const std::string& goalText,
                                                             const json& options,
                                                             const std::string& why) {
  s.replanPending = options.value("replan", true);
  auto inv = std::make_unique<Invalidation>();
  inv->planId = planId;
  inv->goalText = goalText;
  inv->options = options;
  inv->version = s.version;
  inv->why = why;
  // The new version starts where the running actions will have brought the world: they are
  // not planned again, and their outcome is checked against it when it arrives.
  inv->snapshot = std::make_unique<State>(*s.world);
  // A belief-aware replan plans from the beliefs the running actions will have brought too:
  // a crane that sees the robot loaded must not be planned as believing it empty.
  std::map<EntityId, State*> beliefs;
  if (beliefAware(options))
    for (auto& [agent, belief] : s.beliefs)
      beliefs[agent] = &inv->beliefs.emplace(agent, *belief).first->second;
  try {
    assumeRunning(s, *inv->snapshot, beliefs, true);
  } catch (const EvalError& e) {
    spdlog::warn("session {}: assuming the running actions' effects: {}", s.id, e.what());
  }
  inv->snapshot->commit();
  for (auto& [agent, belief] : inv->beliefs) belief.commit();
  inv->snapshotUpdates = s.updatesApplied;
  return inv;
}

// Under the session's lock: no executable plan can be published now. True the first time for
// this reason: the caller then says so once, after the lock (publishStall), and the session
// waits for the next update.
bool Service::markStalled(Session& s, const std::string& why) {
  s.replanPending = false;
  if (s.stalled == why) return false;
  s.stalled = why;
  return true;
}

void Service::publishStall(Session& s, const std::string& planId, const std::string& why) {
  s.events->publish("execution_stalled", {{"plan", planId}, {"reason", why}});
}

void Service::replan(const std::shared_ptr<Session>& s, std::unique_ptr<Invalidation> inv) {
  json event = {{"plan", inv->planId}, {"version", inv->version}, {"reason", inv->why}};
  if (!inv->geometry.is_null()) event["geometry"] = inv->geometry;  // the obstacle, its voxels
  s->events->publish("plan_invalidated", event);
  auto notPending = [&] {
    std::lock_guard lock(s->mutex);
    s->replanPending = false;
  };
  if (!inv->options.value("replan", true)) return notPending();
  {
    std::unique_lock lock(s->mutex);
    if (s->replansLeft <= 0) {
      std::string why = "no executable plan after " + std::to_string(kReplansPerUpdate) +
                        " replans since the last update (last: " + inv->why + ")";
      bool say = markStalled(*s, why);
      lock.unlock();
      if (say) publishStall(*s, inv->planId, why);
      return;
    }
    --s->replansLeft;
  }
  Goal goal;
  try {
    goal = compileGoal(*s->model, inv->goalText);
  } catch (const DiagnosticError&) {
    return notPending();
  }
  Response err;
  auto job = submit(s, s->model, std::move(inv->snapshot), std::move(goal), inv->goalText,
                    inv->options, &err, inv->planId, false, inv->snapshotUpdates, &inv->beliefs);
  if (!job) {
    notPending();
    s->events->publish("replan_failed", {{"plan", inv->planId}, {"reason", err.body["error"]}});
  }
}

void Service::checkPlanStillValid(const std::shared_ptr<Session>& s, const std::string& reason) {
  std::unique_ptr<Invalidation> inv;
  {
    std::lock_guard lock(s->mutex);
    inv = planCheck(*s, reason);
  }
  if (inv) replan(s, std::move(inv));
}

}  // namespace hatp::server
