#pragma once
// HTN search over partially ordered method bodies (each linearisation explored lazily): depth
// first with chronological backtracking, branch and bound on cost, limits, cancellation, the
// search techniques for recursive domains, and hooks for the modules that plug into it. The
// engine is planner/src/search/ (docs/planner.md, "Search").
#include <atomic>
#include <chrono>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "hatp/eval.hpp"
#include "hatp/model.hpp"
#include "hatp/state.hpp"

namespace hatp {

// First: stop at the first plan. Optimal: branch and bound. All: enumerate every plan (no
// pruning; each one goes to SearchOptions::onPlan), returning the cheapest.
enum class SearchMode { First, Optimal, All };

enum class PlanStatus {
  Optimal,          // search space exhausted: least cost among the methods' plans
  First,            // mode first: the first plan found, optimality not checked
  BestBeforeLimit,  // a limit (time, nodes, depth bound) cut the search: best plan found so far
  NoPlan,           // search space exhausted, no plan
  LimitNoPlan,      // a limit (time, nodes, depth bound) cut the search and no plan was found
  Cancelled,        // cancelled by the caller (the best plan so far, if any, is attached)
  Error,            // a run-time error in the domain (see SearchResult::error)
};
const char* statusName(PlanStatus s);

struct PlanAction {
  uint32_t action = 0;
  std::vector<Value> args;
  double cost = 0, duration = 0;
  uint32_t treeNode = kNone;
  uint32_t alternative = 0;  // which geometric alternative the predicates were asked for
  std::vector<std::shared_ptr<const Attachment>> attachments;
  bool inserted = false;  // run by a hook's proposal (ActionInsertions), not by a method
};

struct PlanTreeNode {
  uint32_t parent = kNone;
  bool primitive = false;
  uint32_t task = 0;  // action id or compound task id
  std::vector<Value> args;
  uint32_t method = kNone;     // compound: the method used
  int32_t decomposition = -1;  // compound: index, or -1 when the goal already held
  std::vector<Value> frame;    // compound: the method's variables (params then bindings)
  uint32_t action = kNone;     // primitive: index in Plan::actions
  std::vector<uint32_t> children;
};

struct Plan {
  std::vector<PlanAction> actions;
  std::vector<PlanTreeNode> tree;
  std::vector<uint32_t> roots;  // one per goal task
  double cost = 0;              // sum of action costs
  double penalty = 0;           // soft-rule penalties added by a judge
};

struct SearchStats {
  uint64_t nodes = 0;  // task expansions and choice retries
  uint64_t backtracks = 0;
  uint64_t plansFound = 0;  // complete plans accepted (each better than the previous)
  uint64_t prunedByBound = 0;
  uint64_t rejectedByJudge = 0;
  uint32_t maxDepth = 0;
  bool depthBoundHit = false;
  // One counter per technique (SearchTechniques; docs/planner.md has the table).
  uint64_t loopPrunes = 0;          // loopCheck
  uint64_t ancestorPrunes = 0;      // pruneRepeatedAncestors
  uint64_t cacheHits = 0;           // failureCacheEntries
  uint64_t restarts = 0;            // restartNodes: rounds ended by their cut
  uint64_t goalPrunes = 0;          // pruneUnreachableGoal
  uint64_t failedTaskPrunes = 0;    // pruneFailedTasks
  uint32_t bindingsIndexed = 0;     // indexedBindings: SELECTs reading a set or an atom
  uint32_t bindingsDeferred = 0;    // deferBindings: SELECTs bound before a later subtask
  uint64_t boundPrunes = 0;         // remainingCostBound: cuts the cost alone did not make
  uint64_t duplicatePrunes = 0;     // duplicateDetection: repeats not expanded again
  uint64_t duplicateEntries = 0;    // duplicateDetection: (state, network) pairs kept
  bool duplicateTableFull = false;  // duplicateDetection: the memory cap stopped new entries
  uint32_t methodsReordered = 0;    // cheapestFirst: methods whose decompositions it reorders
  uint64_t failureRecords = 0;      // explainFailures: failures recorded as the deepest so far
  // The best lower bound proven on the cost of every plan (cheaper than costBound) when the
  // search stopped: the plan's cost when it is proven optimal; below it after a limit (the
  // optimality gap is cost - lowerBound); +infinity when no plan exists.
  double lowerBound = 0;
  double milliseconds = 0;
  double firstPlanMilliseconds = -1;
};

// A view of the partial plan during the search (valid only during the call).
struct StepView {
  uint32_t action;
  std::span<const Value> args;
  double cost, duration;
  // ActionHook::afterApply only, for hooks that want them: the (attribute, entity) pairs the
  // action's effects wrote.
  std::span<const AccessLog::Access> writes = {};
};

// Judges plans for rules the methods do not encode (social rules).
class PlanJudge {
 public:
  virtual ~PlanJudge() = default;
  // Called after each action is applied; false prunes every plan with this prefix.
  virtual bool acceptPrefix(std::span<const StepView> steps, const State& state) = 0;
  // A complete plan: nullopt rejects it, otherwise a non-negative penalty added to its cost.
  virtual std::optional<double> judgePlan(const Plan& plan, const State& finalState) = 0;
  // A lower bound on the penalty of every completion of the prefix last accepted (soft rules
  // whose penalty only grows); branch and bound prunes when cost + this bound reaches the best.
  virtual double prefixPenalty() const { return 0; }
  // The name of a hard rule that made the last acceptPrefix or judgePlan reject (null: none
  // named); valid while the judge lives.
  virtual const std::string* lastRejectedRule() const { return nullptr; }
  // Duplicate detection with a judge: true when the judge's verdicts on every completion of
  // an accepted prefix depend only on the states from now on and on what
  // appendContinuationKey writes of the prefix, and it adds no penalty (hard rules only).
  virtual bool keysContinuation() const { return false; }
  // Appends what of the accepted prefix `steps` the verdicts on its completions depend on.
  virtual void appendContinuationKey(std::span<const StepView> steps,
                                     std::vector<Value>& out) const {
    (void)steps, (void)out;
  }
};

// Ground actions a hook proposes to run before an action it blocks (belief synchronisation:
// tell the actor what it must know first). Each proposal is one alternative; the search tries
// them in order and branch and bound keeps the cheapest plan. Flat, reused between calls.
class ActionInsertions {
 public:
  void clear() {
    actions_.clear();
    argBegin_.assign(1, 0);
    proposalBegin_.assign(1, 0);
    args_.clear();
  }
  // Appends an action to the proposal being built; endProposal() closes it.
  void add(uint32_t action, std::span<const Value> args) {
    actions_.push_back(action);
    args_.insert(args_.end(), args.begin(), args.end());
    argBegin_.push_back(static_cast<uint32_t>(args_.size()));
  }
  void endProposal() {
    if (actions_.size() > proposalBegin_.back())
      proposalBegin_.push_back(static_cast<uint32_t>(actions_.size()));
  }
  size_t proposals() const { return proposalBegin_.size() - 1; }
  // Actions [first, last) of proposal k, as indices for action() and args().
  uint32_t first(size_t k) const { return proposalBegin_[k]; }
  uint32_t last(size_t k) const { return proposalBegin_[k + 1]; }
  uint32_t action(uint32_t i) const { return actions_[i]; }
  std::span<const Value> args(uint32_t i) const {
    return std::span<const Value>(args_.data() + argBegin_[i], argBegin_[i + 1] - argBegin_[i]);
  }

 private:
  std::vector<uint32_t> actions_, argBegin_{0}, proposalBegin_{0};
  std::vector<Value> args_;
};

// Why a hook blocked an action, in ids (ActionHook::explainBlock): whose view of the world
// blocked it and what that view gets wrong. Text is made from it after the search.
struct HookBlock {
  EntityId agent = kNone;      // the agent whose beliefs blocked the action (kNone: not known)
  uint32_t condition = kNone;  // a conjunct of the action's precondition that fails there
  AttrId attr = kNone;         // a fact the agent gets wrong (kNone: none named)
  EntityId entity = kNone;
  Value believed = kNull, actual = kNull;  // an atom's values in that view and in the world
  bool believedUnknown = false;            // the agent does not know the fact
};

// Observes applied actions (belief states, geometry). Changes must be undone through
// State::pushUndo so that backtracking restores them with the world.
class ActionHook {
 public:
  virtual ~ActionHook() = default;
  // Once the action's preconditions hold in `state`, before its effects; false blocks it.
  // When it blocks, a hook may add proposals to `insert` (null for an action that is itself
  // inserted): the search then runs a proposal's actions first and tries the action again.
  virtual bool beforeApply(const StepView& step, State& state, ActionInsertions* insert) {
    (void)step, (void)state, (void)insert;
    return true;
  }
  // After the action's effects; false rejects the action (e.g. geometrically infeasible).
  virtual bool afterApply(const StepView& step, State& state) = 0;
  // True to receive StepView::writes in afterApply (costs a log of the effects).
  virtual bool wantsWrites() const { return false; }
  // Why the last beforeApply or afterApply that returned false blocked `step`; asked, with the
  // state as it was then, only when the search keeps that block as its deepest failure.
  virtual HookBlock explainBlock(const StepView& step, State& state) {
    (void)step, (void)state;
    return {};
  }
};

// The search techniques for recursive domains (docs/planner.md, "Search techniques": one table
// lists each switch, its counter in SearchStats and its hatp_ipc_bench flag). The loop check and
// the failure memory hash the world state only: they are off when a judge or hooks are set,
// and in mode All.
struct SearchTechniques {
  // Prune a compound task whose (state, task, arguments, remaining task network) repeats an
  // expansion on the current path. Sound: the repeat's plans are no cheaper than the first's.
  bool loopCheck = true;
  // Prune a compound task that an ancestor (one of the nearest 256) decomposed with the same
  // arguments in the same state (left recursion: get_to(v, l) -> get_to(v, l2) drive(l2, l);
  // actions that undo each other in between). Ends such infinite descents, but may miss plans
  // that need the nesting.
  bool pruneRepeatedAncestors = false;
  // Mode First: remember up to this many (state, network) pairs whose search failed, and prune
  // them when met again (0: off). A lossy table of 8 bytes per entry.
  uint32_t failureCacheEntries = 0;
  // Mode First, with the failure cache: remember a compound task (with its arguments, in a
  // state) whose every decomposition failed before it completed, whatever came after it, and
  // prune it when met again in that state under any continuation. Failures that a depth cut,
  // the goal prune or a cache hit (both depend on what follows) took part in are not kept. A
  // failure that relied on the repeated-ancestor or loop prune of its branch is kept too, so
  // that a left recursion (get_to(v, l) -> get_to(v, l2) drive(l2, l)) becomes a depth-first
  // graph search with visited marks instead of an enumeration of every simple path; when such a
  // record was used and the search ends without a plan, it runs again from scratch without
  // them, so the answer is that of the search without this switch (in at most twice the nodes).
  bool pruneFailedTasks = false;
  // Mode First: restarts. Round r runs depth first with a budget of restartNodes * 2^r nodes;
  // odd rounds also cap the nesting at 8 * 2^(r / 2) (iterative deepening: short recursions
  // first). The failure cache is kept between rounds. 0: one unbounded run.
  uint32_t restartNodes = 0;
  // When the last goal task is an action (HDDL's state goal, `__goal`): prune a compound task
  // when the ground conjuncts of that action's precondition cannot all hold at the end, by a
  // relaxed test (deletes and order ignored) over the actions the remaining task network can
  // still reach. Sound: it removes no plan. Off with a judge or hooks (they may insert actions).
  bool pruneUnreachableGoal = false;
  // SELECT candidates from the set or atom a condition conjunct ties the variable to
  // (`x >> o.s`, `o.a == x`) instead of every entity of the type (same order).
  bool indexedBindings = true;
  // Bind a SELECT without condition in a totally ordered body just before the first subtask
  // that uses its variable (same candidates; the subtasks before it are not redone per value).
  bool deferBindings = false;
  // A body's last subtask (a tail call) counts one level of nesting against depthLimit, like
  // any other subtask: this bounds unbounded tail recursions (`Forever(X) -> step(X)
  // Forever(X)`). false (HDDL): a tail call keeps its body's nesting, as the agenda does not
  // grow on it, so long tail recursions (Towers: one level per move, 2^n - 1 moves) are bounded
  // by the node, time and memory limits only, and the loop check ends those that repeat a state.
  bool tailCallsNest = true;
  // Keep, in ids, the failure after the most actions applied (then the most tree nodes) and
  // describe it in SearchResult::explanation when no plan is found: a compare per failure, the
  // copying only when a failure is deeper than every earlier one.
  bool explainFailures = true;
  // Branch and bound: cut a branch when cost so far + a lower bound of every task still to do
  // reaches the best plan's cost (planner/src/search/remaining_bound.hpp; per task symbol, to
  // a fixpoint over the methods). Admissible: it removes no plan cheaper than the best.
  bool remainingCostBound = true;
  // Mode Optimal: do not expand again a compound task whose (state, task, arguments, remaining
  // network) was expanded at a lower or equal cost (duplicate_detection.hpp): a hash checked by
  // an exact comparison, with at most duplicateMemoryMB of entries. Sound. Like the loop check
  // it knows the world state only: off with a judge or hooks, and with deferBindings.
  bool duplicateDetection = true;
  uint32_t duplicateMemoryMB = 256;
  // Try a method's decompositions cheapest remaining-cost bound first (cheapest_first.hpp;
  // the methods keep their order): the same plans, the cheap ones sooner.
  bool cheapestFirst = false;

  // The profile measured on the IPC 2020 total-order track (bench/ipc/README.md): loop check,
  // repeated ancestors, a 4M-entry failure cache with failed tasks, indexed and deferred
  // bindings, the goal prune, tail calls that do not nest; restarts stay off (measured, they
  // cost more than they gain). applyHddlSearchDefaults (hddl.hpp) sets it with mode First.
  static SearchTechniques hddlProfile();
  bool operator==(const SearchTechniques&) const = default;
};

// The technique switches are SearchTechniques' (a base, so `options.loopCheck` reads as a
// field of the options; `techniques()` is the whole set, e.g. `o.techniques() = hddlProfile()`).
struct SearchOptions : SearchTechniques {
  SearchMode mode = SearchMode::Optimal;
  std::optional<std::chrono::milliseconds> timeLimit;
  std::optional<uint64_t> nodeLimit;
  uint32_t depthLimit = 10000;  // nesting of decompositions
  const std::atomic<bool>* cancel = nullptr;
  PlanJudge* judge = nullptr;
  std::vector<ActionHook*> hooks;
  uint32_t maxAlternatives = 1;  // geometric alternatives tried per action (strategy 2)
  double costBound = std::numeric_limits<double>::infinity();  // only plans cheaper than this
  // Called with every complete plan the judge accepts that becomes the best so far (every
  // accepted plan in mode All).
  std::function<void(const Plan&)> onPlan;

  SearchTechniques& techniques() { return *this; }
  const SearchTechniques& techniques() const { return *this; }
};

// Where a search that found no plan failed deepest (SearchTechniques::explainFailures). Fields
// that do not apply to the kind are empty.
struct FailureExplanation {
  // method_precondition, binding, action_precondition, blocked (by a hook: beliefs, geometry),
  // social_rule, cost_bound
  std::string kind;
  uint32_t actionsApplied = 0, treeNodes = 0;  // how deep: the partial plan then
  std::string task;    // the compound task being decomposed: "HandleObject(CUP1, TABLE1)"
  std::string method;  // its method, and the decomposition (index; name when it has one)
  int32_t decomposition = -1;
  std::string decompositionName;
  std::string action;     // the ground action, for the action kinds: "Pick(PR2, CUP1, TABLE1)"
  std::string condition;  // the conjunct that does not hold, or the binding, as written
  std::string location;   // where it is written: file:line:column
  std::string rule;       // social_rule: the hard rule that rejects the plan
  std::string agent;      // blocked: whose beliefs
  std::string fact;       // blocked: a fact the agent gets wrong ("CUP1.isOn")
  std::string believed, actual;  // blocked: its value for the agent and in the world
  std::vector<std::pair<std::string, std::string>> bindings;  // the method's variables then
  // method_precondition: the task's other decompositions whose preconditions failed at the
  // same depth (so "no decomposition applies" names each one's failing conjunct).
  struct OtherDecomposition {
    std::string method;
    int32_t decomposition = -1;
    std::string condition, location;
  };
  std::vector<OtherDecomposition> alsoFailed;
  std::vector<std::string> within;  // the enclosing tasks, innermost first (at most 8)
  std::string message;              // all of it in one sentence
};

struct SearchResult {
  PlanStatus status = PlanStatus::NoPlan;
  std::optional<Plan> plan;
  SearchStats stats;
  std::string error;  // PlanStatus::Error: "file:line:column: message"
  // no_plan and limit_no_plan, with explainFailures: where the search failed deepest.
  std::optional<FailureExplanation> explanation;
};

// Runs the search from `state`, which is left as it was given.
SearchResult search(const Model& model, State& state, const Goal& goal,
                    const SearchOptions& options = {});

}  // namespace hatp
