#pragma once
// The orderings a belief-aware plan relies on beyond its actions' reads and writes: who sees
// an observable change depends on who is co-present at that moment, so an action that changes
// co-presence (a human leaving or coming back) must stay on the same side of that change when
// the team executes the plan in parallel. Executed in another order, an unseen move becomes
// seen (or the reverse) and the informs the plan has (or lacks) are wrong.
#include <vector>

#include "hatp/beliefs/belief_model.hpp"
#include "hatp/search.hpp"
#include "hatp/state.hpp"
#include "hatp/streams.hpp"

namespace hatp::beliefs {

// Replays `plan` from `world` (not modified). For each action with an effect on an observable
// attribute, the facts its observers depend on are read, with the evaluator's access log, from
// the co-presence predicate (each tracked non-participant against each participant, before
// and after the action, as BeliefTracker::afterApply decides) and the rule's `if` predicate;
// for each action of a tracked agent, the inferable facts it is in a position to learn and
// what that position reads. Every other action that writes such a fact keeps its plan order
// with the action: one CausalLink::Observation per (pair of actions, fact), from < to.
// Limit: predicates written in C++ (a geometric canSee) report no reads, so nothing is
// ordered for them.
std::vector<CausalLink> observationOrderings(const BeliefModel& bm, const State& world,
                                             const Plan& plan);

}  // namespace hatp::beliefs
