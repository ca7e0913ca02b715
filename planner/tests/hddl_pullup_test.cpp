// Compile-time transformations of HDDL methods (HddlOptions::pullup, orderBindings): the
// conditions they add, the literals they must leave alone, the node counts they save, and
// plans that stay valid under the untransformed domain.
#include <gtest/gtest.h>

#include <chrono>
#include <string>

#include "hatp/hddl.hpp"
#include "hatp/hddl_verify.hpp"
#include "hatp/state.hpp"
#include "hddl_test_util.hpp"

namespace hatp {
namespace {

using hddltest::input;
using hddltest::plan;
using hddltest::text;
using hddltest::texts;
using hddltest::transforms;

const ast::Decomposition& decomposition(const HddlTranslation& t, const std::string& name) {
  for (const auto& md : t.program.methods)
    for (const auto& d : md.decompositions)
      if (d.name == name) return d;
  throw std::runtime_error("no method " + name);
}

// Towers of Hanoi as in the IPC domain: `move_abstract`'s method names the ring and the objects
// it leaves and lands on, which only the action's precondition constrains.
const char* kHanoi =
    R"((define (domain hanoi) (:requirements :typing :hierarchy :negative-preconditions)
  (:types ring tower - obj)
  (:predicates (on ?r - ring ?o - obj) (top ?o - obj ?t - tower) (smaller ?r - ring ?o - obj))
  (:task shift :parameters (?n - ring ?a ?b ?c - tower))
  (:task move_abstract :parameters (?a ?b - tower))
  (:method m-shift-one :parameters (?n - ring ?a ?b ?c - tower) :task (shift ?n ?a ?b ?c)
    :precondition (not (on ?n ?n))
    :ordered-subtasks (and (move_abstract ?a ?c)))
  (:method m-mv :parameters (?r - ring ?o1 - obj ?a - tower ?o2 - obj ?b - tower)
    :task (move_abstract ?a ?b)
    :ordered-subtasks (move ?r ?o1 ?a ?o2 ?b))
  (:action move :parameters (?r - ring ?o1 - obj ?a - tower ?o2 - obj ?b - tower)
    :precondition (and (top ?r ?a) (top ?o2 ?b) (on ?r ?o1) (smaller ?r ?o2))
    :effect (and (not (on ?r ?o1)) (on ?r ?o2) (not (top ?r ?a)) (top ?o1 ?a)
                 (not (top ?o2 ?b)) (top ?r ?b))))
)";

// Moves the top ring of t1 to t3, then back and forth: 6 moves, each binding 3 variables.
const char* kHanoiProblem = R"((define (problem h) (:domain hanoi)
  (:objects r1 r2 r3 r4 r5 r6 - ring t1 t2 t3 - tower)
  (:htn :ordered-subtasks (and (move_abstract t1 t3) (move_abstract t3 t2) (move_abstract t2 t3)
                               (move_abstract t3 t1) (move_abstract t1 t2) (move_abstract t2 t1)))
  (:init (on r1 r2) (on r2 r3) (on r3 r4) (on r4 r5) (on r5 r6) (on r6 t1) (top r1 t1) (top t2 t2)
         (top t3 t3)
         (smaller r1 r2) (smaller r1 r3) (smaller r1 r4) (smaller r1 r5) (smaller r1 r6)
         (smaller r1 t1) (smaller r1 t2) (smaller r1 t3)))
)";

TEST(HddlPullup, LeadingActionPreconditionsBindTheFreeVariables) {
  auto t = translateHddl(input(kHanoi, kHanoiProblem));
  const ast::Decomposition& d = decomposition(t, "m-mv");
  EXPECT_TRUE(d.preconditions.empty());
  ASSERT_EQ(d.bindings.size(), 3u);
  // Declaration order ?r ?o1 ?o2: ?r comes from ?a's reverse index of (top ?r ?a), then ?o1
  // from ?r's set.
  EXPECT_EQ(d.bindings[0].var, "?r");
  EXPECT_EQ(texts(d.bindings[0].condition), "(__inv_top ?a ?r)");
  EXPECT_EQ(d.bindings[1].var, "?o1");
  EXPECT_EQ(texts(d.bindings[1].condition), "(on ?r ?o1)");
  EXPECT_EQ(d.bindings[2].var, "?o2");
  // ?o2: both ?b's reverse index of `top` and ?r's `smaller` hold its candidates (the search
  // reads the smaller set).
  EXPECT_EQ(texts(d.bindings[2].condition), "(__inv_top ?b ?o2), (smaller ?r ?o2)");
  for (const auto& b : d.bindings) EXPECT_EQ(b.kind, ast::Binding::Kind::Select);
  // The passes' counters: m-mv got the four literals above; `top` is read through its index
  // twice, mirrored by the effects of `move` and by the three `top` facts.
  EXPECT_EQ(t.stats.pullup.methods, 1u);
  EXPECT_EQ(t.stats.pullup.literals, 4u);
  EXPECT_EQ(t.stats.reverseIndex.predicates, 1u);
  EXPECT_EQ(t.stats.reverseIndex.conjuncts, 2u);
  EXPECT_EQ(t.stats.reverseIndex.mirrorFacts, 3u);

  auto off = translateHddl(input(kHanoi, kHanoiProblem), transforms(false));
  const ast::Decomposition& o = decomposition(off, "m-mv");
  ASSERT_EQ(o.bindings.size(), 3u);
  for (const auto& b : o.bindings) EXPECT_TRUE(b.condition.empty()) << b.var;
  EXPECT_EQ(off.stats.pullup.literals, 0u);
  EXPECT_EQ(off.stats.pullup.rounds, 0u);
  EXPECT_EQ(off.stats.reverseIndex.conjuncts, 0u);
  EXPECT_EQ(off.stats.reverseIndex.mirrorFacts, 0u);
}

TEST(HddlPullup, SamePlanInFewerNodesAndValidWithoutTheTransformations) {
  HddlProblem on = compileHddl(input(kHanoi, kHanoiProblem));
  HddlProblem off =
      compileHddl(input(kHanoi, kHanoiProblem), FunctionRegistry(), transforms(false));
  SearchResult a = plan(on), b = plan(off);
  ASSERT_TRUE(a.plan) << statusName(a.status);
  ASSERT_TRUE(b.plan) << statusName(b.status);
  std::string ipcOn = planToIpc(*on.model, *a.plan), ipcOff = planToIpc(*off.model, *b.plan);
  EXPECT_EQ(ipcOn, ipcOff);  // the same first plan: only failing candidates are cut
  EXPECT_NE(ipcOn.find("0 move r1 r2 t1 t3 t3"), std::string::npos) << ipcOn;
  // Checked against the domain as written (no pulled-up conditions) and as compiled.
  VerifyResult plain = verifyIpcPlan(*off.model, off.goal, ipcOn);
  EXPECT_TRUE(plain.valid) << plain.violation;
  VerifyResult own = verifyIpcPlan(*on.model, on.goal, ipcOn);
  EXPECT_TRUE(own.valid) << own.violation;
  // Without pullup every (ring, object, object) triple is tried at each move.
  EXPECT_LE(a.stats.nodes * 10, b.stats.nodes) << a.stats.nodes << " vs " << b.stats.nodes;
}

// `prep ?x` makes (ready ?x) true, which `use ?x ?y` needs: that literal must not be pulled up
// (the method would never apply); (ok ?y), which nothing before `use` writes, is. In m-later,
// the static (pair ?x ?y) of `use2` after the compound `wait` is pulled up, but not (ok ?y),
// which `wait` makes true (pulled up, it would cut the only plan), nor the written (mark ?y).
const char* kOrder =
    R"((define (domain order) (:requirements :typing :hierarchy :negative-preconditions)
  (:types thing)
  (:predicates (ready ?x - thing) (ok ?y - thing) (pair ?x ?y - thing) (mark ?y - thing)
               (done))
  (:task go :parameters (?x - thing))
  (:task later :parameters (?x - thing))
  (:task wait)
  (:method m-go :parameters (?x ?y - thing) :task (go ?x)
    :ordered-subtasks (and (prep ?x) (use ?x ?y)))
  (:method m-later :parameters (?x ?y - thing) :task (later ?x)
    :ordered-subtasks (and (wait) (use2 ?x ?y) (fin ?y)))
  (:method m-wait :parameters () :task (wait) :ordered-subtasks (and (tick)))
  (:action prep :parameters (?x - thing) :precondition (not (ready ?x)) :effect (ready ?x))
  (:action use :parameters (?x ?y - thing) :precondition (and (ready ?x) (ok ?y) (not (= ?x ?y)))
    :effect (done))
  (:action use2 :parameters (?x ?y - thing) :precondition (and (pair ?x ?y) (ok ?y))
    :effect (mark ?y))
  (:action fin :parameters (?y - thing) :precondition (mark ?y) :effect (not (mark ?y)))
  (:action tick :parameters () :effect (ok b)))
)";

const char* kOrderProblem = R"((define (problem o) (:domain order)
  (:objects a b c - thing)
  (:htn :ordered-subtasks (and (go a) (later b)))
  (:init (ok a) (ok c) (pair b b)))
)";

TEST(HddlPullup, LiteralsAnEarlierSubtaskMayChangeStayWithTheirAction) {
  auto t = translateHddl(input(kOrder, kOrderProblem));
  const ast::Decomposition& go = decomposition(t, "m-go");
  ASSERT_EQ(go.bindings.size(), 1u);
  EXPECT_EQ(texts(go.preconditions), "!(ready ?x)");  // prep's, which comes first
  EXPECT_EQ(texts(go.bindings[0].condition), "(ok ?y), !?x == ?y");
  const ast::Decomposition& later = decomposition(t, "m-later");
  ASSERT_EQ(later.bindings.size(), 1u);
  // (pair ?x ?y) is static; (ok ?y) follows the compound `wait`, which changes it: not pulled.
  EXPECT_EQ(texts(later.bindings[0].condition), "(pair ?x ?y)");

  HddlProblem p = compileHddl(input(kOrder, kOrderProblem));
  SearchResult r = plan(p);
  ASSERT_TRUE(r.plan) << statusName(r.status);
  std::string ipc = planToIpc(*p.model, *r.plan);
  // use a c (a itself is excluded by the pulled equality, b is not ok), then tick makes b ok.
  EXPECT_NE(ipc.find("use a c"), std::string::npos) << ipc;
  EXPECT_NE(ipc.find("use2 b b"), std::string::npos) << ipc;
  HddlProblem plain =
      compileHddl(input(kOrder, kOrderProblem), FunctionRegistry(), transforms(false));
  VerifyResult v = verifyIpcPlan(*plain.model, plain.goal, ipc);
  EXPECT_TRUE(v.valid) << v.violation;
}

// ?late, generated by the set (at ?i _) of the bound ?i, is bound before ?free, declared first,
// which nothing generates (it is then scanned with (near ?free ?late)).
const char* kGen = R"((define (domain gen) (:requirements :typing :hierarchy)
  (:types item place)
  (:predicates (at ?i - item ?l - place) (near ?a ?b - place))
  (:task fetch :parameters (?i - item))
  (:method m-fetch :parameters (?i - item ?free - place ?late - place) :task (fetch ?i)
    :precondition (and (near ?free ?late) (at ?i ?late))
    :ordered-subtasks (and (take ?i ?late ?free)))
  (:action take :parameters (?i - item ?l ?m - place) :precondition (at ?i ?l)
    :effect (and (not (at ?i ?l)) (at ?i ?m))))
)";

const char* kGenProblem = R"((define (problem g) (:domain gen)
  (:objects i1 - item p1 p2 p3 - place)
  (:htn :ordered-subtasks (and (fetch i1)))
  (:init (at i1 p3) (near p2 p3)))
)";

TEST(HddlPullup, GeneratedVariablesAreBoundFirst) {
  auto t = translateHddl(input(kGen, kGenProblem));
  const ast::Decomposition& d = decomposition(t, "m-fetch");
  ASSERT_EQ(d.bindings.size(), 2u);
  EXPECT_EQ(d.bindings[0].var, "?late");
  EXPECT_EQ(texts(d.bindings[0].condition), "(at ?i ?late)");
  EXPECT_EQ(d.bindings[1].var, "?free");
  EXPECT_EQ(texts(d.bindings[1].condition), "(__inv_near ?late ?free)");  // reverse index
  EXPECT_EQ(t.stats.bindingOrder.moved, 1u);                              // ?late, before ?free
  auto off = translateHddl(input(kGen, kGenProblem), transforms(false));
  const ast::Decomposition& o = decomposition(off, "m-fetch");
  ASSERT_EQ(o.bindings.size(), 2u);
  EXPECT_EQ(o.bindings[0].var, "?free");
  EXPECT_EQ(off.stats.bindingOrder.moved, 0u);

  HddlProblem p = compileHddl(input(kGen, kGenProblem));
  SearchResult r = plan(p);
  ASSERT_TRUE(r.plan) << statusName(r.status);
  EXPECT_NE(planToIpc(*p.model, *r.plan).find("take i1 p3 p2"), std::string::npos);
}

// Transport: `deliver` first drives the truck (`get_to`, compound, writes `at` of vehicles),
// then `load`s the package, whose one method's action needs (at ?v ?l) and (at ?p ?l). Those
// are `load`'s entry conditions. (at ?p ?l1) is pulled up into m-deliver: what get_to writes
// is `at` of a vehicle, and a package is no vehicle. (at ?v ?l1) is not (get_to writes it).
// `carry` does the same for any locatable ?x, which may be a vehicle: nothing is pulled there.
const char* kTransport =
    R"((define (domain transport) (:requirements :typing :hierarchy :negative-preconditions)
  (:types package vehicle - locatable location locatable - object)
  (:predicates (at ?x - locatable ?l - location) (road ?a ?b - location)
               (in ?p - package ?v - vehicle))
  (:task deliver :parameters (?p - package ?l - location))
  (:task carry :parameters (?x - locatable))
  (:task get_to :parameters (?v - vehicle ?l - location))
  (:task load :parameters (?v - vehicle ?l - location ?p - package))
  (:task grab :parameters (?v - vehicle ?l - location ?x - locatable))
  (:task unload :parameters (?v - vehicle ?l - location ?p - package))
  (:method m-deliver :parameters (?l1 ?l2 - location ?p - package ?v - vehicle)
    :task (deliver ?p ?l2)
    :ordered-subtasks (and (get_to ?v ?l1) (load ?v ?l1 ?p) (get_to ?v ?l2) (unload ?v ?l2 ?p)))
  (:method m-carry :parameters (?l1 - location ?x - locatable ?v - vehicle) :task (carry ?x)
    :ordered-subtasks (and (get_to ?v ?l1) (grab ?v ?l1 ?x)))
  (:method m-load :parameters (?v - vehicle ?l - location ?p - package) :task (load ?v ?l ?p)
    :ordered-subtasks (and (pick_up ?v ?l ?p)))
  (:method m-grab :parameters (?v - vehicle ?l - location ?x - locatable) :task (grab ?v ?l ?x)
    :ordered-subtasks (and (touch ?v ?l ?x)))
  (:method m-unload :parameters (?v - vehicle ?l - location ?p - package)
    :task (unload ?v ?l ?p) :ordered-subtasks (and (drop ?v ?l ?p)))
  (:method m-drive :parameters (?v - vehicle ?a ?b - location) :task (get_to ?v ?b)
    :ordered-subtasks (and (drive ?v ?a ?b)))
  (:method m-via :parameters (?v - vehicle ?a ?b - location) :task (get_to ?v ?b)
    :ordered-subtasks (and (get_to ?v ?a) (drive ?v ?a ?b)))
  (:method m-here :parameters (?v - vehicle ?l - location) :task (get_to ?v ?l)
    :ordered-subtasks (and (noop ?v ?l)))
  (:action drive :parameters (?v - vehicle ?a ?b - location)
    :precondition (and (at ?v ?a) (road ?a ?b)) :effect (and (not (at ?v ?a)) (at ?v ?b)))
  (:action noop :parameters (?v - vehicle ?l - location) :precondition (at ?v ?l) :effect ())
  (:action pick_up :parameters (?v - vehicle ?l - location ?p - package)
    :precondition (and (at ?v ?l) (at ?p ?l)) :effect (and (not (at ?p ?l)) (in ?p ?v)))
  (:action touch :parameters (?v - vehicle ?l - location ?x - locatable)
    :precondition (and (at ?v ?l) (at ?x ?l)) :effect ())
  (:action drop :parameters (?v - vehicle ?l - location ?p - package)
    :precondition (and (at ?v ?l) (in ?p ?v)) :effect (and (not (in ?p ?v)) (at ?p ?l))))
)";

// Six places in a ring; the package is at the far side (l3); trucks t1 and t2.
const char* kTransportProblem = R"((define (problem t) (:domain transport)
  (:objects l0 l1 l2 l3 l4 l5 - location p1 - package t1 t2 - vehicle)
  (:htn :ordered-subtasks (and (deliver p1 l0) (carry t2)))
  (:init (at t1 l0) (at t2 l5) (at p1 l3)
         (road l0 l1) (road l1 l2) (road l2 l3) (road l3 l4) (road l4 l5) (road l5 l0)
         (road l1 l0) (road l2 l1) (road l3 l2) (road l4 l3) (road l5 l4) (road l0 l5)))
)";

TEST(HddlPullup, EntryConditionsOfCompoundSubtasksPassSubtasksThatCannotWriteThem) {
  auto t = translateHddl(input(kTransport, kTransportProblem));
  const ast::Decomposition& d = decomposition(t, "m-deliver");
  ASSERT_EQ(d.bindings.size(), 2u);
  // ?l1 comes from the package's place, so it is bound first; ?v stays free.
  EXPECT_EQ(d.bindings[0].var, "?l1");
  EXPECT_EQ(texts(d.bindings[0].condition), "(at ?p ?l1)");
  EXPECT_EQ(d.bindings[1].var, "?v");
  EXPECT_EQ(texts(d.bindings[1].condition), "");
  // ?x may be a vehicle, which get_to moves: its place stays with the action.
  const ast::Decomposition& c = decomposition(t, "m-carry");
  for (const auto& b : c.bindings) EXPECT_EQ(texts(b.condition), "") << b.var;
  EXPECT_EQ(texts(c.preconditions), "");

  HddlProblem on = compileHddl(input(kTransport, kTransportProblem));
  HddlProblem off =
      compileHddl(input(kTransport, kTransportProblem), FunctionRegistry(), transforms(false));
  SearchResult a = plan(on), b = plan(off);
  ASSERT_TRUE(a.plan) << statusName(a.status);
  ASSERT_TRUE(b.plan) << statusName(b.status);
  std::string ipc = planToIpc(*on.model, *a.plan);
  EXPECT_NE(ipc.find("pick_up t1 l3 p1"), std::string::npos) << ipc;
  EXPECT_NE(ipc.find("drop t1 l0 p1"), std::string::npos) << ipc;
  VerifyResult plain = verifyIpcPlan(*off.model, off.goal, ipc);
  EXPECT_TRUE(plain.valid) << plain.violation;
  // Without it, every place is tried for ?l1, each after driving there.
  EXPECT_LT(a.stats.nodes, b.stats.nodes) << a.stats.nodes << " vs " << b.stats.nodes;
}

}  // namespace
}  // namespace hatp
