// The search engine. Everything it allocates lives in stacks that backtracking truncates:
// agenda nodes, variable frames, candidate lists, plan steps and tree nodes; the world state is
// restored through its trail. A choice point records the heights of these stacks.
#include <algorithm>
#include <bit>

#include "ancestor_prune.hpp"
#include "cheapest_first.hpp"
#include "deferred_bindings.hpp"
#include "duplicate_detection.hpp"
#include "failure_explainer.hpp"
#include "failure_memory.hpp"
#include "goal_reachability.hpp"
#include "hatp/eval.hpp"
#include "hatp/search.hpp"
#include "indexed_bindings.hpp"
#include "loop_check.hpp"
#include "network_hash.hpp"
#include "remaining_bound.hpp"
#include "remaining_subtasks.hpp"
#include "restarts.hpp"
#include "stacks.hpp"
#include "verdict.hpp"

namespace hatp {

const char* statusName(PlanStatus s) {
  switch (s) {
    case PlanStatus::Optimal:
      return "optimal";
    case PlanStatus::First:
      return "first";
    case PlanStatus::BestBeforeLimit:
      return "best_before_limit";
    case PlanStatus::NoPlan:
      return "no_plan";
    case PlanStatus::LimitNoPlan:
      return "limit_no_plan";
    case PlanStatus::Cancelled:
      return "cancelled";
    case PlanStatus::Error:
      return "error";
  }
  return "?";
}

namespace {

using engine::Agenda;
using engine::AncestorPrune;
using engine::BindGen;
using engine::CheapestFirst;
using engine::DeferredBindings;
using engine::DuplicateDetection;
using engine::FailureExplainer;
using engine::FailureMemory;
using engine::forEachRemainingSubtask;
using engine::GoalReachability;
using engine::IndexedBindings;
using engine::LateBindings;
using engine::LoopCheck;
using engine::NetworkHash;
using engine::RemainingBound;
using engine::Restarts;
using engine::StepRec;
using engine::SubtaskOrder;
using engine::TreeRec;
using engine::Verdict;
using Clock = std::chrono::steady_clock;

enum class ChoiceKind : uint8_t { Order, Method, Bind, LateBind, ActionAlt, Repair };

// applyAction's `repair` argument: a fresh action, proposal k of a hook (resumed), the action
// again after a proposal ran, or an action of a proposal.
constexpr uint32_t kFresh = kNone, kRepaired = kNone - 1, kInserted = kNone - 2;

struct Choice {
  ChoiceKind kind;
  size_t trail;
  uint32_t agendaTop, valuesTop, stepsTop, treeTop, attachTop, viewTop, frameTrailTop;
  double cost;
  uint32_t agenda;      // Order: the body whose next task is chosen; LateBind: the body
  uint64_t remaining;   // Order: ready tasks not yet tried; LateBind: the subtask
  uint32_t task;        // Method: compound id; ActionAlt: action id
  uint32_t args, argc;  // Method/ActionAlt: the task's arguments
  uint32_t cont;        // continuation agenda
  uint32_t parentTree;
  uint32_t methodPos;  // Method: position in the compound's method list
  int32_t decomp;      // Method: next decomposition (-1: check the goal first)
  uint32_t method;     // Bind
  uint32_t binding;    // Bind: index of the binding; LateBind: index in the subtask's list
  uint32_t env;        // Bind, LateBind
  uint32_t candidates, count, pos;  // Bind, LateBind: candidate list in values
  uint32_t treeNode;                // Bind: the decomposition's tree node
  uint32_t alternative;             // ActionAlt: next alternative; Repair: the action's alternative
  uint32_t depth;                   // Method/Bind: nesting depth of the body to push
  uint32_t pathTop;                 // Engine::pathSize_
  uint32_t pathIndex;               // Method: the expansion's index on the path, or kNone
  uint32_t repair;                  // Repair: the next proposal to try

  // ActionAlt and Repair: the action evaluated again when the choice is resumed.
  void setAction(uint32_t actionId, uint32_t actionArgs, uint32_t actionArgc, uint32_t continuation,
                 uint32_t parent, uint32_t alt) {
    task = actionId;
    args = actionArgs;
    argc = actionArgc;
    cont = continuation;
    parentTree = parent;
    alternative = alt;
  }
};

class Engine {
 public:
  Engine(const Model& model, State& state, const Goal& goal, const SearchOptions& options)
      : m_(model),
        state_(state),
        goal_(goal),
        opt_(options),
        eval_(model, state),
        indexed_(model),
        deferred_(model),
        hash_(model, state, agenda_, values_),
        ancestors_(tree_, values_),
        goalReach_(model, goal, agenda_, values_, steps_, eval_),
        bound_(model, goal, agenda_),
        duplicates_(state, hash_),
        cheapest_(model),
        explain_(model, tree_, values_) {
    agenda_.reserve(256);
    values_.reserve(1024);
    choices_.reserve(256);
    steps_.reserve(128);
    tree_.reserve(256);
    view_.reserve(128);
    best_ = options.costBound;
    // The loop check and the failure cache know the world state only (not a judge's or a
    // hook's), and mode All wants every plan, loops included.
    bool worldOnly = !options.judge && options.hooks.empty() && options.mode != SearchMode::All;
    if (options.loopCheck && worldOnly) loop_.prepare();
    // A failure under branch and bound depends on the cost so far: mode First only.
    if (options.failureCacheEntries > 0 && worldOnly && options.mode == SearchMode::First &&
        options.costBound == std::numeric_limits<double>::infinity())
      memory_.prepare(options.failureCacheEntries, options.pruneFailedTasks);
    if (options.pruneRepeatedAncestors) ancestors_.prepare();
    if (options.restartNodes > 0 && options.mode == SearchMode::First)
      restarts_.prepare(options.restartNodes, options.depthLimit);
    depthLimit_ = options.depthLimit;
    if (options.indexedBindings) indexed_.prepare();
    if (options.deferBindings) deferred_.prepare();
    if (options.pruneUnreachableGoal && !options.judge && options.hooks.empty())
      goalReach_.prepare();
    // It prunes against an incumbent: mode Optimal, or a cost bound.
    if (options.remainingCostBound &&
        (options.mode == SearchMode::Optimal ||
         options.costBound < std::numeric_limits<double>::infinity()))
      bound_.prepare(true);
    if (options.cheapestFirst) {
      if (!bound_.ready()) bound_.prepare(false);
      cheapest_.prepare(bound_);
    }
    // Deferred bindings leave variables null in the network that the key does not tell apart;
    // a judge may take part when it says what of the prefix its verdicts depend on.
    bool judgeKeyed = !options.judge || options.judge->keysContinuation();
    if (options.duplicateDetection && options.hooks.empty() && judgeKeyed &&
        options.mode == SearchMode::Optimal && !options.deferBindings)
      duplicates_.prepare(uint64_t(options.duplicateMemoryMB) << 20);
    for (ActionHook* hook : options.hooks) wantsWrites_ = wantsWrites_ || hook->wantsWrites();
    if (options.explainFailures) explain_.prepare();
  }

  SearchResult run() {
    start_ = Clock::now();
    size_t baseTrail = state_.mark();
    try {
      run(baseTrail);
      // Records that relied on the branch emptied the space: the sound search, from scratch.
      if (memory_.rerunWanted() && !stopped_ && !result_.plan) {
        clearSearch(baseTrail);
        memory_.startSoundRun();
        run(baseTrail);
      }
    } catch (const EvalError& e) {
      result_.status = PlanStatus::Error;
      result_.error = formatLoc(e.loc) + ": " + e.what();
      stopped_ = true;
    }
    state_.undoTo(baseTrail);
    collectStats();
    result_.stats.milliseconds = elapsedMs();
    if (result_.status != PlanStatus::Error) result_.status = finalStatus();
    if (result_.status == PlanStatus::NoPlan || result_.status == PlanStatus::LimitNoPlan)
      result_.explanation = explain_.explain();
    return std::move(result_);
  }

 private:
  void collectStats() {
    SearchStats& s = result_.stats;
    s.loopPrunes = loop_.stats().prunes;
    s.ancestorPrunes = ancestors_.stats().prunes;
    s.cacheHits = memory_.stats().cacheHits;
    s.failedTaskPrunes = memory_.stats().failedTaskPrunes;
    s.goalPrunes = goalReach_.stats().prunes;
    s.restarts = restarts_.stats().restarts;
    s.bindingsIndexed = indexed_.stats().indexed;
    s.bindingsDeferred = deferred_.stats().deferred;
    s.failureRecords = explain_.stats().records;
    s.boundPrunes = bound_.stats().prunes;
    s.methodsReordered = cheapest_.stats().reordered;
    s.duplicatePrunes = duplicates_.stats().prunes;
    s.duplicateEntries = duplicates_.stats().entries;
    s.duplicateTableFull = duplicates_.stats().full;
    s.lowerBound = provenLowerBound();
  }

  // The least f = cost + bound of the remaining network over what was not searched when the
  // search stopped: the untried alternatives of the choice points, the branch in progress and
  // the branches a depth or restart cap cut; the best plan's cost when all were searched.
  // Without the bound's tables (not prepared), the rest counts 0: weaker, still a bound.
  double provenLowerBound() {
    bool tables = bound_.ready();
    double lb = std::min(best_, cutLowerBound_);
    if (stoppedInBranch_) lb = std::min(lb, cost_ + (tables ? bound_.network(cur_) : 0));
    for (const Choice& c : choices_) {
      double rest = 0;
      if (!tables) {
        lb = std::min(lb, c.cost);
        continue;
      }
      switch (c.kind) {
        case ChoiceKind::Order:
        case ChoiceKind::LateBind:
          rest = bound_.network(c.agenda);
          break;
        case ChoiceKind::Method:
          rest = bound_.compound(c.task) + bound_.network(c.cont);
          break;
        case ChoiceKind::Bind:
          rest = bound_.body(c.method, c.decomp) + bound_.network(c.cont);
          break;
        case ChoiceKind::ActionAlt:
        case ChoiceKind::Repair:
          rest = bound_.action(c.task) + bound_.network(c.cont);
          break;
      }
      lb = std::min(lb, c.cost + rest);
    }
    return lb;
  }

  // A branch cut by something other than a proof (a depth or restart cap, the repeated-
  // ancestor prune): its f still bounds what it might have held.
  void noteCut(double rest) { cutLowerBound_ = std::min(cutLowerBound_, cost_ + rest); }

  // What branch and bound compares with: the best plan's cost (mode Optimal) or costBound.
  double incumbent() const { return opt_.mode == SearchMode::Optimal ? best_ : opt_.costBound; }

  // ------------------------------------------------------------ main loop
  void run(size_t baseTrail) {
    if (restarts_.on())
      restartLoop(baseTrail);
    else
      loop();
  }

  // Empties the search's stacks and state changes (the failure cache stays).
  void clearSearch(size_t baseTrail) {
    state_.undoTo(baseTrail);
    agenda_.clear();
    hash_.truncate(0);
    goalReach_.truncate(0);
    bound_.truncate(0);
    choices_.clear();
    steps_.clear();
    tree_.clear();
    if (ancestors_.on()) ancestors_.truncate(0);
    view_.clear();
    attachments_.clear();
    frameTrail_.clear();
    pathSize_ = 0;
    memory_.clearPath();
    if (loop_.on()) loop_.clear();
    cost_ = 0;
    stopped_ = false;
    stoppedInBranch_ = false;
  }

  void loop() {
    values_.clear();
    agenda_.push_back({nullptr, 0, 0, kNone, 0, kNone});
    cur_ = 0;
    bool ok = true;
    while (!stopped_) {
      if (!ok) {
        ok = backtrack();
        if (!ok) break;
        continue;
      }
      if ((++result_.stats.nodes & 1023) == 0 && limitReached()) {
        stoppedInBranch_ = true;
        break;
      }
      ok = step();
    }
  }

  // Restarts: rounds of growing budgets; the branch in progress when a round ends did not
  // fail, so its path entries are dropped, not recorded.
  void restartLoop(size_t baseTrail) {
    for (uint32_t round = 0;; ++round) {
      depthLimit_ = restarts_.beginRound(round, result_.stats.nodes);
      loop();
      if (!restarts_.nextRound(stopped_)) return;
      clearSearch(baseTrail);
    }
  }

  bool limitReached() {
    if (restarts_.budgetReached(result_.stats.nodes)) {
      stopped_ = true;
      return true;
    }
    if (opt_.cancel && opt_.cancel->load(std::memory_order_relaxed)) {
      cancelled_ = true;
      stopped_ = true;
    } else if (opt_.nodeLimit && result_.stats.nodes >= *opt_.nodeLimit) {
      limitHit_ = true;
      stopped_ = true;
    } else if (opt_.timeLimit && Clock::now() - start_ >= *opt_.timeLimit) {
      limitHit_ = true;
      stopped_ = true;
    }
    return stopped_;
  }

  double elapsedMs() const {
    return std::chrono::duration<double, std::milli>(Clock::now() - start_).count();
  }

  PlanStatus finalStatus() const {
    bool have = result_.plan.has_value();
    if (cancelled_) return PlanStatus::Cancelled;
    // The depth bound cuts branches too: without it the answer might differ, so it is a limit.
    if (limitHit_ || result_.stats.depthBoundHit)
      return have ? PlanStatus::BestBeforeLimit : PlanStatus::LimitNoPlan;
    if (opt_.mode == SearchMode::First && have) return PlanStatus::First;
    return have ? PlanStatus::Optimal : PlanStatus::NoPlan;
  }

  // One step from the current agenda; false means this branch failed.
  bool step() {
    memory_.onStep(cur_);
    const Agenda a = agenda_[cur_];
    if (!a.body) {
      if (a.done == goal_.size()) return solution();
      const GoalTask& g = goal_[a.done];
      uint32_t args = static_cast<uint32_t>(values_.size());
      values_.insert(values_.end(), g.args.begin(), g.args.end());
      uint32_t cont = pushAgenda({nullptr, a.done + 1, 0, kNone, 0, kNone});
      uint32_t argc = static_cast<uint32_t>(g.args.size());
      if (g.primitive) return applyAction(g.id, args, argc, cont, kNone, 0);
      return expandTask(g.id, args, argc, cont, kNone, 1);
    }
    if (a.done == a.body->allTasks) {
      cur_ = a.next;
      return true;
    }
    if (a.body->sequential) return startSubtask(cur_, static_cast<uint32_t>(a.done));
    uint64_t ready = 0;
    for (uint64_t open = a.body->allTasks & ~a.done; open; open &= open - 1) {
      uint32_t i = static_cast<uint32_t>(std::countr_zero(open));
      if ((a.body->tasks[i].predecessors & ~a.done) == 0) ready |= uint64_t(1) << i;
    }
    uint32_t first = static_cast<uint32_t>(std::countr_zero(ready));
    uint64_t rest = ready & (ready - 1);
    if (rest) {
      Choice& c = pushChoice(ChoiceKind::Order);
      c.agenda = cur_;
      c.remaining = rest;
    }
    return startSubtask(cur_, first);
  }

  bool startSubtask(uint32_t agendaIndex, uint32_t i) {
    if (deferred_.on()) {
      const LateBindings& l = deferred_.of(agenda_[agendaIndex]);
      if (!l.before.empty() && !l.before[i].empty()) return bindLate(agendaIndex, i, 0);
    }
    return runSubtask(agendaIndex, i);
  }

  // Binds subtask i's deferred bindings from position j of its list, then starts it.
  bool bindLate(uint32_t agendaIndex, uint32_t i, uint32_t j) {
    const Agenda a = agenda_[agendaIndex];
    const auto& list = deferred_.of(a).before[i];
    auto di = static_cast<int32_t>(a.body - m_.methods[a.method].decompositions.data());
    for (; j < list.size(); ++j) {
      const BindingSpec& b = a.body->bindings[list[j]];
      uint32_t cands = static_cast<uint32_t>(values_.size());
      uint32_t count = collectCandidates(b, indexed_.generator(a.method, di, list[j]), a.env);
      if (count == 0) {
        if (deeperFailure())
          explain_.binding(a.method, di, list[j], values_.data() + a.env, a.tree, steps_.size());
        return false;
      }
      // Trailed: an unbound deferred variable is null (the network hashes see it so).
      frameTrail_.push_back({a.env + b.slot, kNull});
      values_[a.env + b.slot] = values_[cands];
      if (count == 1) {
        values_.resize(cands);
        continue;
      }
      Choice& c = pushChoice(ChoiceKind::LateBind);
      c.agenda = agendaIndex;
      c.remaining = i;
      c.binding = j;
      c.env = a.env;
      c.candidates = cands;
      c.count = count;
      c.pos = 1;
    }
    return runSubtask(agendaIndex, i);
  }

  bool runSubtask(uint32_t agendaIndex, uint32_t i) {
    const Agenda a = agenda_[agendaIndex];
    const TaskRef& t = a.body->tasks[i];
    uint32_t args = static_cast<uint32_t>(values_.size());
    values_.resize(values_.size() + t.argsCount);
    for (uint32_t k = 0; k < t.argsCount; ++k)
      values_[args + k] = eval_.eval(m_.lists[t.argsBegin + k], &values_[a.env]);
    uint64_t done = a.body->sequential ? a.done + 1 : a.done | (uint64_t(1) << i);
    // The body's last subtask continues with the body's continuation (tail call): the agenda
    // stays short and a tail-recursive task meets the same continuation again.
    uint32_t cont = done == a.body->allTasks
                        ? a.next
                        : pushAgenda({a.body, done, a.env, a.tree, a.depth, a.next, a.method});
    if (t.primitive) return applyAction(t.id, args, t.argsCount, cont, a.tree, 0);
    bool tail = done == a.body->allTasks;
    return expandTask(t.id, args, t.argsCount, cont, a.tree,
                      tail && !opt_.tailCallsNest ? a.depth : a.depth + 1);
  }

  uint32_t pushAgenda(Agenda a) {
    agenda_.push_back(a);
    return static_cast<uint32_t>(agenda_.size() - 1);
  }

  Choice& pushChoice(ChoiceKind kind) {
    Choice c{};
    c.kind = kind;
    c.trail = state_.mark();
    c.agendaTop = static_cast<uint32_t>(agenda_.size());
    c.valuesTop = static_cast<uint32_t>(values_.size());
    c.stepsTop = static_cast<uint32_t>(steps_.size());
    c.treeTop = static_cast<uint32_t>(tree_.size());
    c.attachTop = static_cast<uint32_t>(attachments_.size());
    c.viewTop = static_cast<uint32_t>(view_.size());
    c.frameTrailTop = static_cast<uint32_t>(frameTrail_.size());
    c.pathTop = pathSize_;
    c.pathIndex = kNone;
    c.cost = cost_;
    choices_.push_back(c);
    return choices_.back();
  }

  void restore(const Choice& c) {
    state_.undoTo(c.trail);
    // Deferred bindings first: they may be in frames above the choice's values.
    while (frameTrail_.size() > c.frameTrailTop) {
      values_[frameTrail_.back().first] = frameTrail_.back().second;
      frameTrail_.pop_back();
    }
    agenda_.resize(c.agendaTop);
    hash_.truncate(c.agendaTop);
    goalReach_.truncate(c.agendaTop);
    bound_.truncate(c.agendaTop);
    values_.resize(c.valuesTop);
    steps_.resize(c.stepsTop);
    tree_.resize(c.treeTop);
    if (ancestors_.on()) ancestors_.truncate(c.treeTop);
    attachments_.resize(c.attachTop);
    view_.resize(c.viewTop);
    cost_ = c.cost;
    while (pathSize_ > c.pathTop) popPath();
  }

  // Resumes the most recent choice point with an untried alternative.
  bool backtrack() {
    while (!choices_.empty()) {
      if (stopped_) return false;
      ++result_.stats.backtracks;
      if ((++result_.stats.nodes & 1023) == 0 && limitReached()) return false;
      Choice& c = choices_.back();
      restore(c);
      if (resume(choices_.size() - 1)) return true;
    }
    return false;
  }

  bool resume(size_t index) {
    Choice& c = choices_[index];
    switch (c.kind) {
      case ChoiceKind::Order: {
        uint32_t i = static_cast<uint32_t>(std::countr_zero(c.remaining));
        c.remaining &= c.remaining - 1;
        uint32_t agenda = c.agenda;
        if (!c.remaining) choices_.pop_back();
        cur_ = agenda;
        return startSubtask(agenda, i);
      }
      case ChoiceKind::Method:
        return nextMethod(index);
      case ChoiceKind::Bind: {
        Value v = values_[c.candidates + c.pos];
        ++c.pos;
        const DecompositionSchema& d = m_.methods[c.method].decompositions[c.decomp];
        uint32_t env = c.env, method = c.method, binding = c.binding, cont = c.cont,
                 tree = c.treeNode, depth = c.depth;
        int32_t decomp = c.decomp;
        if (c.pos >= c.count) choices_.pop_back();
        values_[env + d.bindings[binding].slot] = v;
        return bindFrom(method, decomp, env, binding + 1, cont, tree, depth);
      }
      case ChoiceKind::LateBind: {
        Value v = values_[c.candidates + c.pos];
        ++c.pos;
        uint32_t agenda = c.agenda, j = c.binding, env = c.env;
        auto i = static_cast<uint32_t>(c.remaining);
        if (c.pos >= c.count) choices_.pop_back();
        const Agenda& a = agenda_[agenda];
        values_[env + a.body->bindings[deferred_.of(a).before[i][j]].slot] = v;
        cur_ = agenda;
        return bindLate(agenda, i, j + 1);
      }
      case ChoiceKind::ActionAlt: {
        Choice copy = c;
        choices_.pop_back();
        return applyAction(copy.task, copy.args, copy.argc, copy.cont, copy.parentTree,
                           copy.alternative);
      }
      case ChoiceKind::Repair: {
        Choice copy = c;
        choices_.pop_back();
        return applyAction(copy.task, copy.args, copy.argc, copy.cont, copy.parentTree,
                           copy.alternative, copy.repair);
      }
    }
    return false;
  }

  // ------------------------------------------------------------ compound tasks
  bool expandTask(uint32_t compound, uint32_t args, uint32_t argc, uint32_t cont,
                  uint32_t parentTree, uint32_t depth) {
    if (depth > depthLimit_) {
      if (depthLimit_ < opt_.depthLimit)
        restarts_.onCapCut();
      else
        result_.stats.depthBoundHit = true;
      noteCut(cutRest(compound, cont));
      return pruned(Verdict::depthCut());
    }
    if (bound_.on())
      if (Verdict v = bound_.check(cost_, bound_.compound(compound), cont, incumbent()); v.pruned)
        return pruned(v);
    if (ancestors_.on())
      if (Verdict v = ancestors_.check(compound, args, argc, parentTree, state_.fingerprint());
          v.pruned) {
        noteCut(cutRest(compound, cont));
        return pruned(v);
      }
    if (goalReach_.on())
      if (Verdict v = goalReach_.check(compound, args, argc, cont); v.pruned) return pruned(v);
    uint32_t pathIndex = kNone;
    if (loop_.on() || memory_.on() || duplicates_.on()) {
      uint64_t taskKey = 0;
      if (memory_.failedTasksOn()) {
        taskKey = hash_.groundTaskKey(compound, args, argc);
        if (Verdict v = memory_.checkTask(taskKey); v.pruned) return pruned(v);
      }
      uint64_t key = hash_.networkKey(compound, args, argc, cont);
      if (memory_.on())
        if (Verdict v = memory_.checkNetwork(key); v.pruned) return pruned(v);
      if (loop_.on())
        if (Verdict v = loop_.check(key); v.pruned) return pruned(v);
      if (duplicates_.on())
        if (Verdict v = checkDuplicate(key, compound, args, argc, cont); v.pruned)
          return pruned(v);
      if (loop_.on() || memory_.on()) pathIndex = pushPath(key, taskKey);
    }
    result_.stats.maxDepth = std::max(result_.stats.maxDepth, depth);
    Choice& c = pushChoice(ChoiceKind::Method);
    c.pathIndex = pathIndex;
    c.task = compound;
    c.args = args;
    c.argc = argc;
    c.cont = cont;
    c.parentTree = parentTree;
    c.methodPos = 0;
    c.decomp = -1;
    c.depth = depth;
    return nextMethod(choices_.size() - 1);
  }

  // With a judge, what of the prefix its verdicts depend on joins the key.
  Verdict checkDuplicate(uint64_t key, uint32_t compound, uint32_t args, uint32_t argc,
                         uint32_t cont) {
    judgeKey_.clear();
    if (opt_.judge) {
      refreshViews();
      opt_.judge->appendContinuationKey(view_, judgeKey_);
      for (Value v : judgeKey_) key = engine::combine(key, static_cast<uint64_t>(v));
    }
    return duplicates_.check(key | 1, cost_, compound, args, argc, cont, judgeKey_);
  }

  double cutRest(uint32_t compound, uint32_t cont) {
    return bound_.on() ? bound_.compound(compound) + bound_.network(cont) : 0;
  }

  // Every prune's verdict goes to the failure memory, the one reader of its dependencies.
  bool pruned(const Verdict& v) {
    memory_.note(v);
    return false;
  }

  bool argsFit(const std::vector<ParamInfo>& params, uint32_t args) const {
    for (size_t i = 0; i < params.size(); ++i) {
      Value v = values_[args + i];
      if (params[i].type.kind == BaseKind::Entity && v != kNull &&
          (v < 0 || static_cast<size_t>(v) >= m_.entities.size() ||
           !m_.isInstance(static_cast<EntityId>(v), params[i].type.entityType)))
        return false;
    }
    return true;
  }

  uint32_t newFrame(uint32_t size, uint32_t args, uint32_t argc) {
    uint32_t env = static_cast<uint32_t>(values_.size());
    values_.resize(values_.size() + std::max(size, argc), kNull);
    std::copy_n(values_.begin() + args, argc, values_.begin() + env);
    return env;
  }

  // Tries the next applicable decomposition of the Method choice at `index`.
  bool nextMethod(size_t index) {
    const CompoundTask& ct = m_.compoundTasks[choices_[index].task];
    while (choices_[index].methodPos < ct.methods.size()) {
      Choice& c = choices_[index];
      uint32_t methodId = ct.methods[c.methodPos];
      const MethodSchema& ms = m_.methods[methodId];
      if (c.decomp < 0) {
        if (!argsFit(ms.params, c.args)) {
          ++c.methodPos;
          continue;
        }
        c.decomp = 0;
        if (ms.goal != kNone) {
          uint32_t env = newFrame(ms.frameSize, c.args, c.argc);
          bool achieved = eval_.test(ms.goal, &values_[env]);
          values_.resize(c.valuesTop);
          if (achieved) {
            // The task is achieved: it decomposes into nothing, no alternative is tried.
            ++c.methodPos;
            c.decomp = -1;
            Choice copy = c;
            choices_.pop_back();
            uint32_t node = addTree({copy.parentTree, false, copy.task, copy.args, copy.argc,
                                     methodId, -1, newFrame(ms.frameSize, copy.args, copy.argc),
                                     std::max(ms.frameSize, copy.argc), kNone});
            (void)node;
            cur_ = copy.cont;
            return true;
          }
        }
      }
      if (static_cast<size_t>(c.decomp) >= ms.decompositions.size()) {
        ++c.methodPos;
        c.decomp = -1;
        continue;
      }
      int32_t di = c.decomp++;
      if (cheapest_.on()) di = cheapest_.at(methodId, di);
      const DecompositionSchema& d = ms.decompositions[di];
      uint32_t env = newFrame(ms.frameSize, c.args, c.argc);
      if (!eval_.test(d.precondition, &values_[env])) {
        if (explain_.asDeep(failureDepth()))
          explain_.methodPrecondition(c.task, c.args, c.argc, methodId, di, &values_[env],
                                      c.parentTree, eval_, steps_.size());
        values_.resize(c.valuesTop);
        continue;
      }
      // The goal was false and the precondition holds: the body's own subtasks count.
      if (bound_.on())
        if (Verdict v = bound_.check(cost_, bound_.body(methodId, di), c.cont, incumbent());
            v.pruned) {
          pruned(v);
          values_.resize(c.valuesTop);
          continue;
        }
      uint32_t cont = c.cont, parentTree = c.parentTree, depth = c.depth;
      uint32_t node = addTree({parentTree, false, c.task, c.args, c.argc, methodId, di, env,
                               std::max(ms.frameSize, c.argc), kNone},
                              c.pathIndex, state_.fingerprint());
      if (lastAlternative(index, ct)) choices_.pop_back();
      return bindFrom(methodId, di, env, 0, cont, node, depth);
    }
    choices_.pop_back();
    return false;
  }

  // True when the Method choice has no untried decomposition left (so it can be dropped).
  bool lastAlternative(size_t index, const CompoundTask& ct) const {
    const Choice& c = choices_[index];
    if (c.methodPos + 1 < ct.methods.size()) return false;
    const MethodSchema& ms = m_.methods[ct.methods[c.methodPos]];
    return static_cast<size_t>(c.decomp) >= ms.decompositions.size();
  }

  // A decomposition's node: its expansion's index on the path and the state's fingerprint.
  [[gnu::always_inline]] uint32_t addTree(TreeRec r, uint32_t path = kNone, uint64_t state = 0) {
    tree_.push_back(r);
    if (ancestors_.on()) ancestors_.onTreeNode(r, path, state);
    return static_cast<uint32_t>(tree_.size() - 1);
  }

  // Binds the decomposition's variables from binding `k` on, then pushes its body.
  bool bindFrom(uint32_t methodId, int32_t di, uint32_t env, uint32_t k, uint32_t cont,
                uint32_t node, uint32_t depth) {
    const DecompositionSchema& d = m_.methods[methodId].decompositions[di];
    const LateBindings* late = deferred_.of(methodId, di);
    for (; k < d.bindings.size(); ++k) {
      if (late && !late->deferred.empty() && late->deferred[k]) continue;
      const BindingSpec& b = d.bindings[k];
      uint32_t cands = static_cast<uint32_t>(values_.size());
      uint32_t count = collectCandidates(b, indexed_.generator(methodId, di, k), env);
      if (count == 0) {
        if (deeperFailure())
          explain_.binding(methodId, di, k, values_.data() + env, node, steps_.size());
        return false;
      }
      values_[env + b.slot] = values_[cands];
      if (count == 1 || b.kind == BindKind::SelectOnce) {
        values_.resize(cands);
        continue;
      }
      Choice& c = pushChoice(ChoiceKind::Bind);
      c.method = methodId;
      c.decomp = di;
      c.binding = k;
      c.env = env;
      c.candidates = cands;
      c.count = count;
      c.pos = 1;
      c.cont = cont;
      c.treeNode = node;
      c.depth = depth;
    }
    cur_ = pushAgenda({&d, 0, env, node, depth, cont, methodId});
    return true;
  }

  uint32_t collectCandidates(const BindingSpec& b, const BindGen& g, uint32_t env) {
    uint32_t start = static_cast<uint32_t>(values_.size());
    auto consider = [&](Value e) {
      values_[env + b.slot] = e;
      if (eval_.test(b.condition, &values_[env])) values_.push_back(e);
      return b.kind == BindKind::SelectOnce && values_.size() > start;
    };
    auto fits = [&](Value e) {
      return e >= 0 && static_cast<size_t>(e) < m_.entities.size() &&
             m_.isInstance(static_cast<EntityId>(e), b.type);
    };
    if (g.kind == BindGen::Set) {
      // Sets are sorted by entity id, the types' member order: the same candidates, in order.
      Value obj = eval_.eval(g.object, &values_[env]);
      if (obj != kNull) {
        std::span<const Value> from = state_.set(g.attr, static_cast<EntityId>(obj));
        if (g.attr2 != kNone && from.size() > 1) {
          Value obj2 = eval_.eval(g.object2, &values_[env]);
          if (obj2 != kNull) {
            std::span<const Value> other = state_.set(g.attr2, static_cast<EntityId>(obj2));
            if (other.size() < from.size()) from = other;
          }
        }
        for (Value e : from)
          if (fits(e) && consider(e)) break;
      }
    } else if (g.kind == BindGen::Atom) {
      Value obj = eval_.eval(g.object, &values_[env]);
      if (obj != kNull) {
        Value e = state_.atom(g.attr, static_cast<EntityId>(obj));
        if (fits(e)) consider(e);
      }
    } else {
      for (EntityId e : m_.types[b.type].members)
        if (consider(e)) break;
    }
    uint32_t count = static_cast<uint32_t>(values_.size() - start);
    if (b.kind == BindKind::SelectOrdered && count > 1) {
      keys_.clear();
      for (uint32_t i = 0; i < count; ++i) {
        values_[env + b.slot] = values_[start + i];
        keys_.push_back({eval_.number(b.relation, &values_[env], 0), values_[start + i]});
      }
      auto cmp = b.descending
                     ? +[](const std::pair<double, Value>& x,
                           const std::pair<double, Value>& y) { return x.first > y.first; }
                     : +[](const std::pair<double, Value>& x, const std::pair<double, Value>& y) {
                         return x.first < y.first;
                       };
      std::stable_sort(keys_.begin(), keys_.end(), cmp);
      for (uint32_t i = 0; i < count; ++i) values_[start + i] = keys_[i].second;
    }
    return count;
  }

  // ------------------------------------------------------------ actions
  bool applyAction(uint32_t actionId, uint32_t args, uint32_t argc, uint32_t cont,
                   uint32_t parentTree, uint32_t alternative, uint32_t repair = kFresh) {
    const ActionSchema& a = m_.actions[actionId];
    if (!argsFit(a.params, args)) return false;
    const uint32_t valuesAtStart = static_cast<uint32_t>(values_.size());
    const uint32_t attachAtStart = static_cast<uint32_t>(attachments_.size());
    // An action whose predicates may offer another geometric instance is a choice point:
    // if it fails now or later, the same action is retried with the next alternative.
    bool canRetry = repair == kFresh && a.callsPredicates && alternative + 1 < opt_.maxAlternatives;
    if (canRetry)
      pushChoice(ChoiceKind::ActionAlt)
          .setAction(actionId, args, argc, cont, parentTree, alternative + 1);
    uint32_t frame = newFrame(a.frameSize, args, argc);
    uint32_t attachBegin = static_cast<uint32_t>(attachments_.size());
    eval_.alternative = alternative;
    // The alternative number is this action's only: whatever is evaluated after it (method
    // preconditions, bindings) asks the predicates for their first answer.
    struct ResetAlternative {
      Evaluator& eval;
      ~ResetAlternative() { eval.alternative = 0; }
    } resetAlternative{eval_};
    eval_.moreAlternatives = false;
    eval_.attachments = a.callsPredicates ? &attachments_ : nullptr;
    bool holds = eval_.test(a.precondition, &values_[frame]);
    eval_.attachments = nullptr;
    if (canRetry && !eval_.moreAlternatives) choices_.pop_back();
    if (!holds) {
      if (deeperFailure())
        explain_.actionPrecondition(actionId, values_.data() + frame, parentTree, eval_,
                                    steps_.size());
      return false;
    }
    double cost = eval_.number(a.cost, &values_[frame], 1.0);
    if (cost < 0)
      throw EvalError(a.loc, "action '" + a.name + "' has a negative cost (" +
                                 std::to_string(cost) + "); costs must be non-negative");
    if (opt_.mode == SearchMode::Optimal && cost_ + cost >= best_) {
      ++result_.stats.prunedByBound;
      return boundFailure(actionId, args, parentTree, best_);
    }
    if (opt_.mode != SearchMode::Optimal && cost_ + cost >= opt_.costBound) {
      ++result_.stats.prunedByBound;
      return boundFailure(actionId, args, parentTree, opt_.costBound);
    }
    if (bound_.on())
      if (Verdict v = bound_.check(cost_, cost, cont, incumbent()); v.pruned) return pruned(v);
    double duration = eval_.number(a.duration, &values_[frame], 1.0);
    StepView view{actionId, std::span<const Value>(&values_[args], argc), cost, duration};
    if (!opt_.hooks.empty()) {
      bool mayRepair = repair != kRepaired && repair != kInserted;
      if (mayRepair) insertions_.clear();
      bool admitted = true;
      for (ActionHook* hook : opt_.hooks)
        if (!hook->beforeApply(view, state_, mayRepair ? &insertions_ : nullptr)) {
          admitted = false;
          if (deeperFailure())
            explain_.blocked(actionId, values_.data() + args, parentTree,
                             hook->explainBlock(view, state_), steps_.size());
          break;
        }
      if (!admitted)
        return mayRepair &&
               runProposal(actionId, args, argc, cont, parentTree, alternative,
                           repair == kFresh ? 0 : repair, valuesAtStart, attachAtStart);
    }
    uint32_t stepIndex = static_cast<uint32_t>(steps_.size());
    uint32_t node = addTree({parentTree, true, actionId, args, argc, kNone, -1, 0, 0, stepIndex});
    steps_.push_back({actionId, args, argc, ++stepSerial_, cost, duration, node, alternative,
                      attachBegin, repair == kInserted});
    cost_ += cost;
    if (wantsWrites_) {
      effectLog_.clear();
      eval_.log = &effectLog_;
    }
    eval_.applyEffects(a.effectsBegin, a.effectsEnd, &values_[frame]);
    eval_.log = nullptr;
    view_.push_back(view);
    if (wantsWrites_) view.writes = effectLog_.writes;
    for (ActionHook* hook : opt_.hooks)
      if (!hook->afterApply(view, state_)) {
        if (deeperFailure())
          explain_.blocked(actionId, values_.data() + args, parentTree,
                           hook->explainBlock(view, state_), steps_.size());
        return false;
      }
    if (opt_.judge) {
      refreshViews();
      if (!opt_.judge->acceptPrefix(view_, state_)) {
        ++result_.stats.rejectedByJudge;
        if (deeperFailure())
          explain_.socialRule(actionId, values_.data() + args, parentTree,
                              opt_.judge->lastRejectedRule(), steps_.size());
        return false;
      }
      double bound = opt_.mode == SearchMode::Optimal ? best_ : opt_.costBound;
      if (cost_ + opt_.judge->prefixPenalty() >= bound) {
        ++result_.stats.prunedByBound;
        return boundFailure(actionId, args, parentTree, bound);
      }
      if (bound_.on())
        if (Verdict v = bound_.check(cost_ + opt_.judge->prefixPenalty(), 0,
                                     repair == kInserted ? kNone : cont, bound);
            v.pruned)
          return pruned(v);
    }
    if (repair != kInserted) cur_ = cont;
    return true;
  }

  // A hook blocked the action and proposed actions to run first: runs proposal k (a choice
  // point over the remaining ones), then the action again, which may not be repaired twice.
  bool runProposal(uint32_t actionId, uint32_t args, uint32_t argc, uint32_t cont,
                   uint32_t parentTree, uint32_t alternative, uint32_t k, uint32_t valuesAtStart,
                   uint32_t attachAtStart) {
    if (k >= insertions_.proposals()) return false;
    if (k + 1 < insertions_.proposals()) {
      Choice& c = pushChoice(ChoiceKind::Repair);
      // As at the start of applyAction: resuming evaluates the action from scratch.
      c.valuesTop = valuesAtStart;
      c.attachTop = attachAtStart;
      c.setAction(actionId, args, argc, cont, parentTree, alternative);
      c.repair = k + 1;
    }
    values_.resize(valuesAtStart);
    attachments_.resize(attachAtStart);
    // The proposal's arguments move to the value stack; inserted actions cannot propose, so
    // insertions_ stays as it is while they run.
    uint32_t begin = insertions_.first(k), end = insertions_.last(k);
    uint32_t argPos = static_cast<uint32_t>(values_.size());
    for (uint32_t i = begin; i < end; ++i) {
      auto insArgs = insertions_.args(i);
      values_.insert(values_.end(), insArgs.begin(), insArgs.end());
    }
    for (uint32_t i = begin; i < end; ++i) {
      uint32_t n = static_cast<uint32_t>(insertions_.args(i).size());
      if (!applyAction(insertions_.action(i), argPos, n, kNone, parentTree, 0, kInserted))
        return false;
      argPos += n;
    }
    return applyAction(actionId, args, argc, cont, parentTree, alternative, kRepaired);
  }

  // The failure explainer's test; its recorders run only when it holds.
  bool deeperFailure() const { return explain_.deeper(failureDepth()); }
  uint64_t failureDepth() const {
    return FailureExplainer::depthKey(steps_.size() * sizeof(StepRec),
                                      tree_.size() * sizeof(TreeRec));
  }

  bool boundFailure(uint32_t actionId, uint32_t args, uint32_t parentTree, double bound) {
    if (deeperFailure())
      explain_.costBound(actionId, values_.data() + args, parentTree, bound, steps_.size());
    return false;
  }

  // values_ may have moved since earlier views were taken.
  void refreshViews() {
    for (size_t i = 0; i < view_.size(); ++i)
      view_[i].args = std::span<const Value>(&values_[steps_[i].args], steps_[i].argc);
  }

  // ------------------------------------------------------------ solutions
  bool solution() {
    Plan plan = materialize();
    double total = plan.cost;
    if (opt_.judge) {
      auto penalty = opt_.judge->judgePlan(plan, state_);
      if (!penalty) {
        ++result_.stats.rejectedByJudge;
        if (deeperFailure())
          explain_.socialRule(kNone, nullptr, kNone, opt_.judge->lastRejectedRule(), steps_.size());
        return false;
      }
      plan.penalty = *penalty;
      total += *penalty;
    }
    if (opt_.mode == SearchMode::All) {
      if (opt_.onPlan) opt_.onPlan(plan);
      if (total >= best_) return false;
    } else if (total >= best_) {
      return false;
    } else if (opt_.onPlan) {
      opt_.onPlan(plan);
    }
    best_ = total;
    ++result_.stats.plansFound;
    if (result_.stats.firstPlanMilliseconds < 0) result_.stats.firstPlanMilliseconds = elapsedMs();
    result_.plan = std::move(plan);
    if (opt_.mode == SearchMode::First) stopped_ = true;
    return false;  // keep searching for a cheaper plan
  }

  Plan materialize() const {
    Plan plan;
    plan.cost = cost_;
    for (const StepRec& s : steps_) {
      PlanAction pa;
      pa.action = s.action;
      pa.args.assign(values_.begin() + s.args, values_.begin() + s.args + s.argc);
      pa.cost = s.cost;
      pa.duration = s.duration;
      pa.treeNode = s.tree;
      pa.alternative = s.alternative;
      pa.inserted = s.inserted;
      plan.actions.push_back(std::move(pa));
    }
    for (size_t i = 0; i < steps_.size(); ++i) {
      uint32_t end = i + 1 < steps_.size() ? steps_[i + 1].attachBegin
                                           : static_cast<uint32_t>(attachments_.size());
      for (uint32_t k = steps_[i].attachBegin; k < end && k < attachments_.size(); ++k)
        plan.actions[i].attachments.push_back(attachments_[k]);
    }
    plan.tree.resize(tree_.size());
    for (size_t i = 0; i < tree_.size(); ++i) {
      const TreeRec& r = tree_[i];
      PlanTreeNode& n = plan.tree[i];
      n.parent = r.parent;
      n.primitive = r.primitive;
      n.task = r.task;
      n.args.assign(values_.begin() + r.args, values_.begin() + r.args + r.argc);
      n.method = r.method;
      n.decomposition = r.decomposition;
      if (!r.primitive)
        n.frame.assign(values_.begin() + r.env, values_.begin() + r.env + r.envSize);
      n.action = r.step;
      if (r.parent == kNone)
        plan.roots.push_back(static_cast<uint32_t>(i));
      else
        plan.tree[r.parent].children.push_back(static_cast<uint32_t>(i));
    }
    return plan;
  }

  std::string formatLoc(SourceLoc loc) const {
    Diagnostic d;
    if (loc.file < m_.sources.names.size()) d.file = m_.sources.names[loc.file];
    d.line = loc.line;
    d.column = loc.column;
    std::string s = d.file.empty() ? "<input>" : d.file;
    if (d.line)
      s.append(":").append(std::to_string(d.line)).append(":").append(std::to_string(d.column));
    return s;
  }

  // ------------------------------------------------------------ the path
  // One entry per compound expansion on the current branch, when the loop check or the failure
  // memory is on; each keeps its own per-entry records.
  uint32_t pushPath(uint64_t key, uint64_t taskKey) {
    if (memory_.on()) memory_.push(key, taskKey, static_cast<uint32_t>(agenda_.size()));
    if (loop_.on()) loop_.push(key);
    return pathSize_++;
  }

  // Backtracking past an expansion: its whole subtree failed.
  void popPath() {
    --pathSize_;
    if (loop_.on()) loop_.pop();
    if (memory_.on()) memory_.pop();
  }

  const Model& m_;
  State& state_;
  const Goal& goal_;
  const SearchOptions& opt_;
  Evaluator eval_;
  // The techniques (docs/planner.md, "Search techniques"), each off until prepared.
  IndexedBindings indexed_;
  DeferredBindings deferred_;
  NetworkHash hash_;
  AncestorPrune ancestors_;
  LoopCheck loop_;
  FailureMemory memory_;
  GoalReachability goalReach_;
  RemainingBound bound_;
  DuplicateDetection duplicates_;
  CheapestFirst cheapest_;
  std::vector<Value> judgeKey_;
  Restarts restarts_;
  FailureExplainer explain_;
  uint32_t pathSize_ = 0;  // expansions on the path (loop check, failure memory)

  std::vector<Agenda> agenda_;
  std::vector<Value> values_;
  std::vector<Choice> choices_;
  std::vector<StepRec> steps_;
  std::vector<TreeRec> tree_;
  std::vector<StepView> view_;
  std::vector<std::shared_ptr<const Attachment>> attachments_;
  std::vector<std::pair<double, Value>> keys_;
  // Restarts: this round's nesting cap and node budget end, and whether either cut it.
  uint32_t depthLimit_ = 0;  // SearchOptions::depthLimit, or a restart round's cap
  uint32_t stepSerial_ = 0;
  std::vector<std::pair<uint32_t, Value>> frameTrail_;  // (value index, old value) of late binds
  ActionInsertions insertions_;
  AccessLog effectLog_;
  bool wantsWrites_ = false;
  uint32_t cur_ = 0;
  double cost_ = 0;
  double best_;
  bool stopped_ = false, cancelled_ = false, limitHit_ = false;
  bool stoppedInBranch_ = false;  // a limit stopped the search before a step of its branch
  double cutLowerBound_ = std::numeric_limits<double>::infinity();  // noteCut
  Clock::time_point start_;
  SearchResult result_;
};

}  // namespace

SearchResult search(const Model& model, State& state, const Goal& goal,
                    const SearchOptions& options) {
  Engine engine(model, state, goal, options);
  return engine.run();
}

}  // namespace hatp
