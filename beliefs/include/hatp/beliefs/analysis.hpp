#pragma once
// Divergences between the agents' beliefs and the world: now, and at every step of a plan,
// with which of them matter for the plan (an action of that agent's relies on the fact).
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <vector>

#include "hatp/beliefs/belief_model.hpp"
#include "hatp/search.hpp"
#include "hatp/state.hpp"

namespace hatp::beliefs {

struct Divergence {
  AttrId attr = kNone;
  EntityId entity = kNone;
  Value world = kNull, belief = kNull;     // atoms (belief may be kUnknown)
  std::vector<Value> worldSet, beliefSet;  // sets
  // For the plan's steps: whether a later action of the agent's reads this fact (in its
  // preconditions) while the belief is still wrong or after an inform corrected it, which
  // action reads it (-1: none) and which inform corrects it (-1: none).
  bool matters = false;
  int64_t neededBy = -1;
  int64_t syncedBy = -1;
};

// Every fact on which `belief` differs from `world` (unknown included), by attribute then
// entity; only entities that have the attribute.
std::vector<Divergence> divergences(const State& world, const State& belief);

struct BeliefReport {
  std::vector<EntityId> agents;  // BeliefModel::agents
  // steps[0]: before the first action; steps[i + 1]: after action i. Per agent (index).
  std::vector<std::vector<std::vector<Divergence>>> steps;
  std::vector<uint32_t> syncActions;  // indices of the inform actions in the plan
  // Actions whose preconditions do not hold in an acting agent's beliefs (a plan made without
  // belief tracking): (action index, agent index).
  std::vector<std::pair<uint32_t, uint32_t>> blocked;
};

// Replays `plan` from `world` with `beliefs` (one state per tracked agent, see
// initialBeliefs) and the observability rules. Throws EvalError on a domain run-time error.
BeliefReport analysePlanBeliefs(const BeliefModel& bm, const State& world,
                                const std::vector<State>& beliefs, const Plan& plan);

// An action executed in the world (a server session's): applies its effects to `world` and
// updates the tracked agents' `beliefs` by the observability rules, as during planning.
// Agents absent from `beliefs` are left alone; both the world and the beliefs change through
// their trails. Returns false, changing nothing, when the
// action is not applicable in its actor's beliefs (it still happened: the caller decides);
// throws EvalError when its effects fail.
bool applyObserved(const BeliefModel& bm, State& world, const std::map<EntityId, State*>& beliefs,
                   uint32_t action, std::span<const Value> args, bool evenIfBlocked = true);

// An action a session executed (reported done): its effects on `world` and on each agent's
// belief in `beliefs`. The agents the observability rules `bm` track learn what they observe
// of it (applyObserved, even if their beliefs did not allow it: it happened); every other
// agent, and every agent without `bm`, observes all its effects. `frame` holds the action's
// arguments first (at least params.size() values). All through the states' trails; throws
// EvalError when the effects fail.
void applyExecuted(const Model& m, const BeliefModel* bm, State& world,
                   const std::map<EntityId, State*>& beliefs, uint32_t action,
                   std::span<const Value> frame);

// {"agent", "entity", "attribute", "world", "belief", "known"} per divergence.
nlohmann::json divergenceJson(const Model& model, const Divergence& d, bool withRelevance);

// The plan JSON's "beliefs" object: agents, sync actions, blocked actions and, per step, the
// divergences per agent.
nlohmann::json reportToJson(const BeliefModel& bm, const BeliefReport& report);

}  // namespace hatp::beliefs
