// Search techniques added for the IPC total-order track: bodies of more than 64 subtasks,
// deferred bindings, restarts, and the prune counters in the plan statistics.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>

#include "hatp/hddl.hpp"
#include "hatp/hddl_verify.hpp"
#include "hatp/plan_io.hpp"
#include "hatp/search.hpp"

namespace hatp {
namespace {

// mark ?o needs (good ?o); (good o) holds for the last object only, so a variable bound by type
// finds its value after trying every other object.
const char* kDomain = R"((define (domain marks)
  (:requirements :typing :hierarchy)
  (:types obj)
  (:predicates (good ?o - obj) (marked ?o - obj))
  (:task chain :parameters ())
  (:action mark :parameters (?o - obj) :precondition (good ?o) :effect (marked ?o))
  (:action tick :parameters (?o - obj) :precondition () :effect ())
  (:method m-chain :parameters (?o - obj) :task (chain)
    :ordered-subtasks (and %BODY%)))
)";

std::string objects(int n) {
  std::string s;
  for (int i = 0; i < n; ++i) s += " o" + std::to_string(i);
  return s;
}

std::string problem(const std::string& htn, int objectCount) {
  return "(define (problem p) (:domain marks) (:objects" + objects(objectCount) + " - obj) (:htn " +
         htn + ") (:init (good o" + std::to_string(objectCount - 1) + ")))";
}

HddlProblem compile(const std::string& body, const std::string& htn, int objectCount) {
  std::string domain = kDomain;
  domain.replace(domain.find("%BODY%"), 6, body);
  HddlInput in;
  in.domainName = "marks-domain.hddl";
  in.domainText = domain;
  in.problemName = "marks.hddl";
  in.problemText = problem(htn, objectCount);
  // The search techniques alone: the compile-time transformations (pullup of the actions'
  // preconditions) would bind these variables against the state before the search sees them.
  HddlOptions options;
  options.pullup = false;
  options.orderBindings = false;
  return compileHddl(in, FunctionRegistry(), options);
}

SearchResult plan(const HddlProblem& p, SearchOptions o) {
  State state(*p.model);
  o.nodeLimit = 5'000'000;
  return search(*p.model, state, p.goal, o);
}

SearchOptions defaults() {
  SearchOptions o;
  applyHddlSearchDefaults(o);
  return o;
}

void expectValid(const HddlProblem& p, const SearchResult& r, size_t actions) {
  ASSERT_TRUE(r.plan) << statusName(r.status);
  EXPECT_EQ(r.plan->actions.size(), actions);
  VerifyResult v = verifyIpcPlan(*p.model, p.goal, planToIpc(*p.model, *r.plan));
  EXPECT_TRUE(v.valid) << v.violation;
}

// An initial network of six variables without condition, each used by one mark.
HddlProblem sixFreeVariables() {
  std::string htn = ":parameters (";
  for (int i = 0; i < 6; ++i) htn += " ?v" + std::to_string(i) + " - obj";
  htn += ") :ordered-subtasks (and";
  for (int i = 0; i < 6; ++i) htn += " (mark ?v" + std::to_string(i) + ")";
  htn += ")";
  return compile("(tick ?o)", htn, 6);
}

TEST(SearchTechniques, BodiesOfMoreThan64SubtasksRunInSequence) {
  // A method of 70 subtasks and an initial network of 70 parameterised subtasks (a hidden
  // method too): both were refused when bodies were limited to 64.
  std::string body;
  for (int i = 0; i < 70; ++i) body += " (tick ?o)";
  std::string htn = ":parameters (?x - obj) :ordered-subtasks (and";
  for (int i = 0; i < 69; ++i) htn += " (tick ?x)";
  htn += " (chain))";
  HddlProblem p = compile(body, htn, 3);
  SearchResult r = plan(p, defaults());
  expectValid(p, r, 139);
}

TEST(SearchTechniques, LongPartialOrderIsRefused) {
  std::string body;
  for (int i = 0; i < 65; ++i) body += " (tick ?o)";
  std::string domain = kDomain;
  // Unordered subtasks: more than 64 cannot be represented.
  domain.replace(domain.find(":ordered-subtasks (and %BODY%)"), 30, ":subtasks (and" + body + ")");
  HddlInput in;
  in.domainName = "marks-domain.hddl";
  in.domainText = domain;
  in.problemName = "marks.hddl";
  in.problemText = problem(":ordered-subtasks (and (chain))", 2);
  // Rejected by the translator (total-order fragment) or by the compiler (the masks' width).
  EXPECT_THROW(compileHddl(in), DiagnosticError);
}

TEST(SearchTechniques, DeferredBindingsAvoidRedoingEarlierSubtasks) {
  // Six variables, each used by one mark: bound up front, a wrong value of the first is only
  // found after every combination of the others; bound just before its mark, one pass.
  HddlProblem p = sixFreeVariables();
  SearchOptions on = defaults(), off = defaults();
  off.deferBindings = false;
  off.restartNodes = 0;
  on.restartNodes = 0;
  SearchResult a = plan(p, on), b = plan(p, off);
  expectValid(p, a, 6);
  expectValid(p, b, 6);
  EXPECT_LT(a.stats.nodes * 20, b.stats.nodes) << a.stats.nodes << " vs " << b.stats.nodes;
}

TEST(SearchTechniques, HddlDefaultsAreTheHddlProfile) {
  SearchOptions o = defaults();
  EXPECT_EQ(o.mode, SearchMode::First);
  EXPECT_EQ(o.techniques(), SearchTechniques::hddlProfile());
  EXPECT_NE(SearchOptions().techniques(), SearchTechniques::hddlProfile());
  SearchOptions p;
  p.techniques() = SearchTechniques::hddlProfile();
  EXPECT_TRUE(p.pruneFailedTasks);
  EXPECT_FALSE(p.tailCallsNest);
}

TEST(SearchTechniques, BindingTechniquesCountTheSelectsTheyChange) {
  // The initial network's six variables (no condition) are deferred; none has a set to read.
  HddlProblem p = sixFreeVariables();
  SearchOptions on = defaults(), off = defaults();
  off.deferBindings = false;
  SearchResult a = plan(p, on), b = plan(p, off);
  EXPECT_GE(a.stats.bindingsDeferred, 6u);
  EXPECT_EQ(b.stats.bindingsDeferred, 0u);
}

TEST(SearchTechniques, RestartsKeepPlansValidAndAreCounted) {
  std::string htn = ":parameters (";
  for (int i = 0; i < 6; ++i) htn += " ?v" + std::to_string(i) + " - obj";
  htn += ") :ordered-subtasks (and";
  for (int i = 0; i < 6; ++i) htn += " (mark ?v" + std::to_string(i) + ")";
  htn += ")";
  HddlProblem p = compile("(tick ?o)", htn, 7);
  SearchOptions o = defaults();
  o.deferBindings = false;  // a search of ~100k nodes: several rounds of 64 nodes first
  o.restartNodes = 64;
  SearchResult r = plan(p, o);
  expectValid(p, r, 6);
  EXPECT_GT(r.stats.restarts, 0u);
  nlohmann::json j = statsToJson(r.stats);
  for (const char* key : {"loop_prunes", "ancestor_prunes", "cache_hits", "restarts"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_EQ(j["restarts"].get<uint64_t>(), r.stats.restarts);
}

// A state goal (g) that only the second method of the first task achieves; each of the 12
// steps after it has two methods with different effects (no failure-cache hit). Without the
// goal prune, the first method of `choose` is refuted after all 4096 combinations of the steps.
HddlProblem compileGoalChoice() {
  HddlInput in;
  in.domainName = "goal-domain.hddl";
  in.domainText = R"((define (domain goalchoice)
  (:requirements :typing :hierarchy)
  (:types obj)
  (:predicates (g) (a ?o - obj) (b ?o - obj))
  (:task choose :parameters ())
  (:task step :parameters (?o - obj))
  (:action noop :parameters () :precondition () :effect ())
  (:action achieve :parameters () :precondition () :effect (g))
  (:action work-a :parameters (?o - obj) :precondition () :effect (a ?o))
  (:action work-b :parameters (?o - obj) :precondition () :effect (b ?o))
  (:method c-1 :parameters () :task (choose) :ordered-subtasks (noop))
  (:method c-2 :parameters () :task (choose) :ordered-subtasks (achieve))
  (:method s-a :parameters (?o - obj) :task (step ?o) :ordered-subtasks (work-a ?o))
  (:method s-b :parameters (?o - obj) :task (step ?o) :ordered-subtasks (work-b ?o))))";
  std::string htn = "(choose)";
  for (int i = 0; i < 12; ++i) htn += " (step o" + std::to_string(i) + ")";
  in.problemName = "goal.hddl";
  in.problemText = "(define (problem p) (:domain goalchoice) (:objects" + objects(12) +
                   " - obj) (:htn :ordered-subtasks (and " + htn + ")) (:init) (:goal (and (g))))";
  return compileHddl(in);
}

TEST(SearchTechniques, UnreachableStateGoalIsPrunedEarly) {
  HddlProblem p = compileGoalChoice();
  SearchOptions on = defaults(), off = defaults();
  on.pruneUnreachableGoal = true;
  off.pruneUnreachableGoal = false;
  SearchResult a = plan(p, on), b = plan(p, off);
  expectValid(p, a, 14);  // with the hidden __goal action
  expectValid(p, b, 14);
  EXPECT_GT(a.stats.goalPrunes, 0u);
  EXPECT_EQ(b.stats.goalPrunes, 0u);
  EXPECT_EQ(statsToJson(a.stats)["goal_prunes"].get<uint64_t>(), a.stats.goalPrunes);
  EXPECT_LT(a.stats.nodes, 100u);
  EXPECT_GT(b.stats.nodes, 4096u);
  // The same first plan: the prune only removes subtrees without a plan.
  for (size_t i = 0; i < a.plan->actions.size(); ++i) {
    EXPECT_EQ(a.plan->actions[i].action, b.plan->actions[i].action) << i;
    EXPECT_EQ(a.plan->actions[i].args, b.plan->actions[i].args) << i;
  }
}

TEST(SearchTechniques, GoalPruneNeedsAchieversInOrderOfTheirPreconditions) {
  // l3 needs a then b (b requires l2, which only a gives): the plan must be found through the
  // chain of achievers. In the other order, (tb) before (ta), no plan exists: the test in any
  // order passes (a and b are both ahead), the test in the network's order refutes (tb) at once.
  HddlInput in;
  in.domainName = "chain-domain.hddl";
  in.domainText = R"((define (domain chain)
  (:requirements :typing :hierarchy)
  (:predicates (l1) (l2) (l3))
  (:task ta :parameters ())
  (:task tb :parameters ())
  (:action a :parameters () :precondition (l1) :effect (and (l2) (not (l1))))
  (:action b :parameters () :precondition (l2) :effect (and (l3) (not (l2))))
  (:action skip :parameters () :precondition () :effect ())
  (:method ta-skip :parameters () :task (ta) :ordered-subtasks (skip))
  (:method ta-a :parameters () :task (ta) :ordered-subtasks (a))
  (:method tb-skip :parameters () :task (tb) :ordered-subtasks (skip))
  (:method tb-b :parameters () :task (tb) :ordered-subtasks (b))))";
  in.problemName = "chain.hddl";
  in.problemText =
      "(define (problem p) (:domain chain) (:htn :ordered-subtasks (and (ta) (tb)))"
      " (:init (l1)) (:goal (and (l3))))";
  HddlProblem p = compileHddl(in);
  SearchOptions on = defaults();
  on.pruneUnreachableGoal = true;
  SearchResult r = plan(p, on);
  expectValid(p, r, 3);  // a, b, __goal
  EXPECT_EQ(r.plan->actions[0].action, p.model->findAction("a"));
  // ta-skip leaves only b, whose precondition l2 nothing left can give: pruned at (tb).
  EXPECT_GT(r.stats.goalPrunes, 0u);
  in.problemText =
      "(define (problem p) (:domain chain) (:htn :ordered-subtasks (and (tb) (ta)))"
      " (:init (l1)) (:goal (and (l3))))";
  HddlProblem q = compileHddl(in);
  SearchResult none = plan(q, on);
  EXPECT_EQ(none.status, PlanStatus::NoPlan);
  EXPECT_EQ(none.stats.goalPrunes, 1u);
  EXPECT_LE(none.stats.nodes, 2u);
}

// The goal (on o0 o1) is undone by put's first method, p-undo (like Blocksworld-GTOHP's
// do_on_table, which takes a block off the one a goal literal wants it on). Each of the 12
// steps after put writes `on` too, but never (on o0 o1): one method adds (on ?o o0), the other
// (on ?o ?o). By attribute every step may give the goal back, so p-undo is only refuted after
// all 4096 combinations of the steps; by argument no step can, and p-undo is refuted at the
// first step. The second network ends with (fix), whose method places any pair (its own
// variables): p-undo is not refuted there, and the first plan keeps it.
HddlInput keyedGoalInput(const std::string& htn, int objectCount, const std::string& held = "") {
  HddlInput in;
  in.domainName = "keyed-domain.hddl";
  in.domainText = R"((define (domain keyed)
  (:requirements :typing :hierarchy)
  (:types obj)
  (:constants o0 - obj)
  (:predicates (on ?x ?y - obj) (a ?o - obj) (b ?o - obj))
  (:task put :parameters (?x ?y - obj))
  (:task place-it :parameters (?x ?y - obj))
  (:task step :parameters (?o - obj))
  (:task fix :parameters ())
  (:action place :parameters (?x ?y - obj) :precondition () :effect (on ?x ?y))
  (:action lift :parameters (?x ?y - obj) :precondition (on ?x ?y) :effect (not (on ?x ?y)))
  (:action work-a :parameters (?o ?c - obj) :precondition () :effect (and (a ?o) (on ?o ?c)))
  (:action work-b :parameters (?o - obj) :precondition () :effect (and (b ?o) (on ?o ?o)))
  (:method p-undo :parameters (?x ?y - obj) :task (put ?x ?y)
    :ordered-subtasks (and (place-it ?x ?y) (lift ?x ?y)))
  (:method p-keep :parameters (?x ?y - obj) :task (put ?x ?y) :ordered-subtasks (place-it ?x ?y))
  (:method m-place :parameters (?x ?y - obj) :task (place-it ?x ?y)
    :ordered-subtasks (place ?x ?y))
  (:method s-a :parameters (?o - obj) :task (step ?o) :ordered-subtasks (work-a ?o o0))
  (:method s-b :parameters (?o - obj) :task (step ?o) :ordered-subtasks (work-b ?o))
  (:method f-any :parameters (?x ?y - obj) :task (fix) :ordered-subtasks (place ?x ?y))))";
  in.problemName = "keyed.hddl";
  std::string objs;
  for (int i = 1; i < objectCount; ++i) objs += " o" + std::to_string(i);
  in.problemText = "(define (problem p) (:domain keyed) (:objects" + objs +
                   " - obj) (:htn :ordered-subtasks (and " + htn + ")) (:init" + held +
                   ") (:goal (and" + held + " (on o0 o1))))";
  return in;
}

void expectSamePlan(const SearchResult& a, const SearchResult& b) {
  ASSERT_TRUE(a.plan && b.plan);
  ASSERT_EQ(a.plan->actions.size(), b.plan->actions.size());
  for (size_t i = 0; i < a.plan->actions.size(); ++i) {
    EXPECT_EQ(a.plan->actions[i].action, b.plan->actions[i].action) << i;
    EXPECT_EQ(a.plan->actions[i].args, b.plan->actions[i].args) << i;
  }
}

TEST(SearchTechniques, GoalPruneMatchesTheArgumentsOfTheAchievers) {
  std::string htn = "(put o0 o1)";
  for (int i = 2; i < 14; ++i) htn += " (step o" + std::to_string(i) + ")";
  HddlProblem p = compileHddl(keyedGoalInput(htn, 14));
  SearchOptions on = defaults(), off = defaults();
  on.pruneUnreachableGoal = true;
  off.pruneUnreachableGoal = false;
  SearchResult a = plan(p, on), b = plan(p, off);
  expectValid(p, a, 14);  // place, 12 steps, __goal
  expectValid(p, b, 14);
  EXPECT_GT(a.stats.goalPrunes, 0u);
  EXPECT_LT(a.stats.nodes, 200u) << a.stats.nodes;
  EXPECT_GT(b.stats.nodes, 4096u) << b.stats.nodes;
  expectSamePlan(a, b);

  // A method's own variables may be any object: (fix) may place (o0 o1) again.
  HddlProblem q = compileHddl(keyedGoalInput("(put o0 o1) (fix)", 3));
  SearchResult c = plan(q, on), d = plan(q, off);
  expectValid(q, c, 4);  // place, lift, place, __goal
  EXPECT_EQ(c.plan->actions[1].action, q.model->findAction("lift"));
  EXPECT_EQ(c.stats.goalPrunes, 0u);
  expectSamePlan(c, d);

  // 70 goal literals, (on o0 o1) last: past the 64 the literal masks hold, tested on its own.
  std::string held;
  for (int i = 1; i < 14 && held.size() < 1000; ++i)
    for (int j = 1; j < 14; ++j)
      if (i != j && std::count(held.begin(), held.end(), '(') < 69)
        held += " (on o" + std::to_string(i) + " o" + std::to_string(j) + ")";
  HddlProblem r = compileHddl(keyedGoalInput(htn, 14, held));
  SearchResult e = plan(r, on), f = plan(r, off);
  expectValid(r, e, 14);
  EXPECT_GT(e.stats.goalPrunes, 0u);
  EXPECT_LT(e.stats.nodes, 200u) << e.stats.nodes;
  EXPECT_GT(f.stats.nodes, 4096u) << f.stats.nodes;
  expectSamePlan(e, f);
}

// Left recursion over a road map (Transport's get_to): the truck is at `leaf`, whose only road
// goes to `bridge`, the only way into `target`; `target` is also next to a clique of eight
// places that come first in the declaration order. Depth-first search tries the clique first,
// and the repeated-ancestor prune only forbids the places on the current path, so each clique
// place is searched once per simple path that reaches it. With pruneFailedTasks a place that
// failed in this state is not searched again: one visit each.
HddlProblem compileRoads() {
  std::string objects, roads;
  for (int i = 0; i < 8; ++i) {
    std::string a = "c" + std::to_string(i);
    objects += " " + a;
    roads += " (road " + a + " target) (road target " + a + ")";
    for (int j = 0; j < 8; ++j)
      if (j != i) roads += " (road " + a + " c" + std::to_string(j) + ")";
  }
  HddlInput in;
  in.domainName = "roads-domain.hddl";
  in.domainText = R"((define (domain roads) (:requirements :typing :hierarchy)
  (:types place truck)
  (:predicates (at ?v - truck ?l - place) (road ?a ?b - place))
  (:task get_to :parameters (?v - truck ?l - place))
  (:method m-drive :parameters (?v - truck ?a ?b - place) :task (get_to ?v ?b)
    :ordered-subtasks (and (drive ?v ?a ?b)))
  (:method m-via :parameters (?v - truck ?a ?b - place) :task (get_to ?v ?b)
    :ordered-subtasks (and (get_to ?v ?a) (drive ?v ?a ?b)))
  (:action drive :parameters (?v - truck ?a ?b - place)
    :precondition (and (at ?v ?a) (road ?a ?b)) :effect (and (not (at ?v ?a)) (at ?v ?b)))))";
  in.problemName = "roads.hddl";
  in.problemText = "(define (problem p) (:domain roads) (:objects" + objects +
                   " target bridge leaf - place t - truck) (:htn :ordered-subtasks (and (get_to t "
                   "target))) (:init (at t leaf) (road leaf bridge) (road bridge leaf) (road "
                   "bridge target) (road target bridge)" +
                   roads + "))";
  return compileHddl(in);
}

TEST(SearchTechniques, TasksThatFailedInAStateAreNotSearchedAgain) {
  HddlProblem p = compileRoads();
  SearchOptions on = defaults(), off = defaults();
  on.pruneFailedTasks = true;
  off.pruneFailedTasks = false;
  off.nodeLimit = 200'000;
  SearchResult a = plan(p, on);
  State state(*p.model);
  SearchResult b = search(*p.model, state, p.goal, off);
  expectValid(p, a, 2);
  std::string ipc = planToIpc(*p.model, *a.plan);
  EXPECT_NE(ipc.find("drive t leaf bridge"), std::string::npos) << ipc;
  EXPECT_NE(ipc.find("drive t bridge target"), std::string::npos) << ipc;
  EXPECT_GT(a.stats.failedTaskPrunes, 0u);
  EXPECT_EQ(statsToJson(a.stats)["failed_task_prunes"].get<uint64_t>(), a.stats.failedTaskPrunes);
  EXPECT_LT(a.stats.nodes, 2000u);
  // Without it: every simple path through the clique (over 100000 of them).
  EXPECT_EQ(b.stats.failedTaskPrunes, 0u);
  EXPECT_GT(b.stats.nodes, 100'000u) << statusName(b.status);
}

// walk moves along a line of n positions, one step and a tail call per position; done ends it
// at the last position (a Towers-like plan: one level of nesting per action).
HddlProblem compileLine(int n) {
  HddlInput in;
  in.domainName = "line-domain.hddl";
  in.domainText = R"((define (domain line)
  (:requirements :typing :hierarchy :method-preconditions)
  (:types pos)
  (:predicates (at ?p - pos) (next ?a - pos ?b - pos) (last ?p - pos))
  (:task walk :parameters (?a - pos))
  (:action step :parameters (?a - pos ?b - pos) :precondition (and (at ?a) (next ?a ?b))
    :effect (and (not (at ?a)) (at ?b)))
  (:method done :parameters (?a - pos) :task (walk ?a) :precondition (last ?a)
    :ordered-subtasks (and))
  (:method walk-on :parameters (?a - pos ?b - pos) :task (walk ?a) :precondition (next ?a ?b)
    :ordered-subtasks (and (step ?a ?b) (walk ?b)))))";
  std::string objs, facts;
  for (int i = 0; i < n; ++i) {
    objs += " p" + std::to_string(i);
    if (i + 1 < n) facts += " (next p" + std::to_string(i) + " p" + std::to_string(i + 1) + ")";
  }
  in.problemName = "line.hddl";
  in.problemText = "(define (problem p) (:domain line) (:objects" + objs +
                   " - pos) (:htn :ordered-subtasks (and (walk p0))) (:init (at p0)" + facts +
                   " (last p" + std::to_string(n - 1) + ")))";
  return compileHddl(in);
}

TEST(SearchTechniques, TailCallsDoNotNestForHddl) {
  // 299 steps, each a tail call of walk: with tail calls nesting, a bound of 100 cuts the walk.
  HddlProblem p = compileLine(300);
  SearchOptions nest = defaults();
  nest.depthLimit = 100;
  nest.tailCallsNest = true;
  SearchResult cut = plan(p, nest);
  EXPECT_EQ(cut.status, PlanStatus::LimitNoPlan);
  EXPECT_TRUE(cut.stats.depthBoundHit);
  SearchOptions o = defaults();
  EXPECT_FALSE(o.tailCallsNest);
  o.depthLimit = 100;
  SearchResult r = plan(p, o);
  expectValid(p, r, 299);
  EXPECT_FALSE(r.stats.depthBoundHit);
  EXPECT_LE(r.stats.maxDepth, 2u);
}

TEST(SearchTechniques, VerifierChecksDeepTailCallsWithoutNesting) {
  // 150000 levels of tail calls: beyond the verifier's nesting bound (100000), which counts
  // only the children that are not last, and beyond what a recursion per level would need of
  // the test thread's stack.
  HddlProblem p = compileLine(150001);
  SearchResult r = plan(p, defaults());
  ASSERT_TRUE(r.plan) << statusName(r.status);
  EXPECT_EQ(r.plan->actions.size(), 150000u);
  VerifyResult v = verifyIpcPlan(*p.model, p.goal, planToIpc(*p.model, *r.plan));
  EXPECT_TRUE(v.valid) << v.violation;
}

}  // namespace
}  // namespace hatp
