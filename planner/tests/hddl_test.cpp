// HDDL input and IPC output: every construct of the supported fragment on small hand-written
// files, diagnostics for malformed or unsupported input (never a crash), and a few problems of
// the IPC 2020 total-order track planned and verified.
#include "hatp/hddl.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>

#include "hatp/eval.hpp"
#include "hatp/plan_io.hpp"
#include "hatp/state.hpp"
#include "hatp/verify.hpp"

namespace hatp {
namespace {

HddlProblem load(const std::string& domain, const std::string& problem, HddlOptions options = {}) {
  HddlInput in;
  in.domainText = domain;
  in.problemText = problem;
  return compileHddl(in, FunctionRegistry(), options);
}

HddlTranslation translate(const std::string& domain, const std::string& problem,
                          HddlOptions options = {}) {
  HddlInput in;
  in.domainText = domain;
  in.problemText = problem;
  return translateHddl(in, options);
}

// The first error, formatted, or "" when both files compile.
std::string firstError(const std::string& domain, const std::string& problem,
                       HddlOptions options = {}) {
  try {
    load(domain, problem, options);
  } catch (const DiagnosticError& e) {
    for (const auto& d : e.diagnostics())
      if (d.severity == Severity::Error) return d.format();
    return "(no error in the diagnostics)";
  }
  return "";
}

SearchResult planFirst(const HddlProblem& p, uint32_t depthLimit = 1000) {
  State state(*p.model);
  SearchOptions o;
  o.mode = SearchMode::First;
  o.depthLimit = depthLimit;
  o.nodeLimit = 20'000'000;
  o.timeLimit = std::chrono::milliseconds(20'000);
  return search(*p.model, state, p.goal, o);
}

// "load t1 p1 l1; drive t1 l1 l2" (hidden actions left out).
std::string actionsOf(const HddlProblem& p, const SearchResult& r) {
  if (!r.plan) return "<no plan>";
  std::string s;
  for (const auto& a : r.plan->actions) {
    const ActionSchema& schema = p.model->actions[a.action];
    if (isHiddenName(schema.name)) continue;
    if (!s.empty()) s += "; ";
    s += schema.name;
    for (size_t k = 0; k < a.args.size(); ++k)
      s += " " + p.model->valueText(schema.params[k].type, a.args[k]);
  }
  return s;
}

VerifyResult verify(const HddlProblem& p, const Plan& plan) {
  State initial(*p.model);
  // Through text, as a stored plan would be read back.
  nlohmann::json j = nlohmann::json::parse(planToJson(*p.model, plan).dump());
  return verifyPlan(*p.model, initial, p.goal, j);
}

// Structural check of an IPC plan: ids unique, every child id defined, every action and
// every non-root decomposition used exactly once as a child. Returns "" or the problem.
std::string checkIpcStructure(const std::string& text, const std::string& domainText) {
  std::istringstream in(text);
  std::string line;
  std::vector<std::string> lines;
  while (std::getline(in, line)) lines.push_back(line);
  if (lines.size() < 3 || lines.front() != "==>" || lines.back() != "<==")
    return "missing ==> or <==";
  std::set<long> actions, decompositions;
  std::vector<long> roots;
  std::map<long, int> usedAsChild;
  size_t i = 1;
  for (; i + 1 < lines.size() && lines[i].rfind("root", 0) != 0; ++i) {
    std::istringstream ls(lines[i]);
    long id;
    if (!(ls >> id)) return "bad action line: " + lines[i];
    if (!actions.insert(id).second) return "duplicate action id " + std::to_string(id);
  }
  if (i + 1 >= lines.size()) return "no root line";
  {
    std::istringstream ls(lines[i].substr(4));
    long id;
    while (ls >> id) roots.push_back(id);
  }
  for (++i; i + 1 < lines.size(); ++i) {
    std::istringstream ls(lines[i]);
    long id;
    if (!(ls >> id)) return "bad decomposition line: " + lines[i];
    if (actions.count(id) || !decompositions.insert(id).second)
      return "duplicate id " + std::to_string(id);
    std::string word;
    while (ls >> word && word != "->") {
    }
    if (word != "->") return "no '->' in: " + lines[i];
    std::string method;
    if (!(ls >> method)) return "no method in: " + lines[i];
    if (domainText.find(method) == std::string::npos)
      return "method " + method + " is not in the domain";
    while (ls >> id) usedAsChild[id]++;
  }
  for (long a : actions)
    if (usedAsChild[a] + std::count(roots.begin(), roots.end(), a) != 1)
      return "action " + std::to_string(a) + " is not used exactly once";
  for (long d : decompositions)
    if (usedAsChild[d] + std::count(roots.begin(), roots.end(), d) != 1)
      return "decomposition " + std::to_string(d) + " is not used exactly once";
  for (const auto& [id, n] : usedAsChild)
    if (!actions.count(id) && !decompositions.count(id))
      return "undefined id " + std::to_string(id);
  return "";
}

// ------------------------------------------------------------------ lexer and structure

TEST(HddlLexer, CommentsCaseOfKeywordsAndPositions) {
  const char* domain = R"(; a comment
(DEFINE (DOMAIN d) ; another
  (:REQUIREMENTS :typing :hierarchy)
  (:TYPES thing)
  (:PREDICATES (p ?x - thing))
  (:TASK t :PARAMETERS (?x - thing))
  (:METHOD m :PARAMETERS (?x - thing) :TASK (t ?x) :ORDERED-SUBTASKS (AND (a ?x)))
  (:ACTION a :PARAMETERS (?x - thing) :PRECONDITION (AND (NOT (p ?x))) :EFFECT (AND (p ?x))))
)";
  const char* problem =
      "(define (problem q) (:domain d) (:objects x1 - thing) (:htn :ordered-subtasks (t x1)) "
      "(:init))";
  auto p = load(domain, problem);
  auto r = planFirst(p);
  EXPECT_EQ(actionsOf(p, r), "a x1");
  EXPECT_EQ(p.domainName, "d");
  EXPECT_EQ(p.problemName, "q");
}

TEST(HddlLexer, ErrorsNameLineAndColumn) {
  const char* ok = "(define (problem q) (:domain d) (:htn :ordered-subtasks ()) (:init))";
  EXPECT_EQ(
      firstError("(define (domain d)\n  (:types a\n", ok),
      "domain.hddl:3:1: error: unexpected end of file: the '(' at line 2, column 3 is not closed");
  EXPECT_EQ(firstError("(define (domain d)))", ok),
            "domain.hddl:1:20: error: unexpected ')' (no '(' is open here)");
  EXPECT_EQ(firstError(std::string("(define (domain d) \x01)"), ok),
            "domain.hddl:1:20: error: unexpected control character 0x01");
  EXPECT_EQ(firstError("", ok),
            "domain.hddl:1:1: error: empty file: expected (define (domain NAME) ...)");
  EXPECT_EQ(firstError("(domain d)", ok),
            "domain.hddl:1:1: error: expected (define (domain NAME) ...)");
  EXPECT_EQ(firstError("(define (domain d))", "(define (problem q) (:domain d) (:bogus))"),
            "problem.hddl:1:33: error: unknown or unsupported problem section ':bogus'");
}

// ------------------------------------------------------------------ types, objects, predicates

const char* kTypesDomain = R"((define (domain types)
  (:requirements :typing)
  (:types truck plane - vehicle vehicle package - thing place Agent int)
  (:constants depot - place hq)
  (:predicates (at ?x - thing ?l - place) (ready) (agent-ok ?a - Agent) (count ?i - int))
  (:task noop :parameters ())
  (:method m :parameters () :task (noop) :ordered-subtasks (and)))
)";

TEST(HddlTypes, HierarchyObjectRootAndBuiltinNames) {
  const char* problem = R"((define (problem p) (:domain types)
    (:objects t1 - truck pl1 - plane pk1 - package l1 - place vehicle - Agent depot - place loose)
    (:htn :ordered-subtasks (noop)) (:init (at t1 l1) (agent-ok vehicle)))
)";
  auto p = load(kTypesDomain, problem);
  const Model& m = *p.model;
  // `vehicle` is also an object's name: the type gets an internal name.
  TypeId object = m.findType("object"), thing = m.findType("thing"),
         vehicle = m.findType("__type_vehicle");
  ASSERT_NE(object, kNone);
  ASSERT_NE(thing, kNone);
  ASSERT_NE(vehicle, kNone);
  EXPECT_EQ(m.types[vehicle].parent, thing);
  EXPECT_EQ(m.types[thing].parent, object);  // a type without a parent derives from object
  EXPECT_EQ(m.types[m.findType("place")].parent, object);
  EXPECT_TRUE(m.isInstance(m.findEntity("t1"), vehicle));
  EXPECT_TRUE(m.isInstance(m.findEntity("t1"), object));
  EXPECT_FALSE(m.isInstance(m.findEntity("l1"), thing));
  // Untyped names are objects; a constant may be repeated among the objects.
  EXPECT_EQ(m.entities[m.findEntity("hq")].type, object);
  EXPECT_EQ(m.entities[m.findEntity("loose")].type, object);
  // Types named like HATP built-ins, or like an object ("vehicle"), get internal names.
  EXPECT_EQ(m.findType("Agent"), m.agentType);
  TypeId agentLike = m.findType("__type_Agent");
  ASSERT_NE(agentLike, kNone);
  EXPECT_EQ(m.entities[m.findEntity("vehicle")].type, agentLike);
  EXPECT_NE(m.findType("__type_int"), kNone);
  EXPECT_EQ(m.findType("vehicle"), kNone);
}

TEST(HddlTypes, WrongTypesAreDiagnosed) {
  const char* base =
      R"((define (domain types) (:types a b) (:predicates (p ?x - a)) (:task t :parameters ())
     (:method m :parameters () :task (t) :ordered-subtasks (and))))";
  EXPECT_EQ(firstError(base, "(define (problem p) (:domain types) (:objects x - b) (:init (p x)))"),
            "problem.hddl:1:64: error: 'x' has type 'b', predicate 'p' expects 'a'");
  EXPECT_EQ(firstError(base, "(define (problem p) (:domain types) (:objects x - c))"),
            "problem.hddl:1:47: error: unknown type 'c' for 'x'");
  EXPECT_EQ(
      firstError("(define (domain d) (:types a - b a - c))", "(define (problem p) (:domain d))"),
      "domain.hddl:1:34: error: type 'a' is declared with two parents ('b' and 'c'): multiple "
      "inheritance is not supported");
}

const char* kArityDomain = R"((define (domain arity)
  (:types loc)
  (:predicates (on) (free ?l - loc) (road ?a ?b - loc) (via ?a ?b ?c - loc) (fixed ?a - loc))
  (:task t :parameters ())
  (:method m :parameters () :task (t) :ordered-subtasks (and))
  (:action switch :parameters (?a ?b ?c - loc) :effect (and (on) (not (free ?a)) (road ?b ?a) (via ?a ?b ?c))))
)";

TEST(HddlPredicates, EveryArityAndStaticness) {
  const char* problem = R"((define (problem p) (:domain arity) (:objects l1 l2 l3 - loc)
     (:htn :ordered-subtasks (and (t) (switch l1 l2 l3)))
     (:init (free l1) (road l1 l2) (road l1 l3) (via l1 l2 l3) (via l3 l3 l1) (fixed l2))))";
  auto p = load(kArityDomain, problem);
  const Model& m = *p.model;
  State s(m);
  EntityId l1 = m.findEntity("l1"), l2 = m.findEntity("l2"), l3 = m.findEntity("l3");
  EntityId world = m.findEntity("__world");
  ASSERT_NE(world, kNone);
  TypeId loc = m.findType("loc");
  AttrId on = m.findAttribute(m.entities[world].type, "on");
  AttrId free = m.findAttribute(loc, "free"), road = m.findAttribute(loc, "road");
  AttrId via = m.findAttribute(loc, "via"), fixed = m.findAttribute(loc, "fixed");
  ASSERT_NE(on, kNone);
  ASSERT_NE(via, kNone);
  EXPECT_FALSE(m.attributes[on].isSet);
  EXPECT_FALSE(m.attributes[free].isSet);
  EXPECT_TRUE(m.attributes[road].isSet);
  EXPECT_EQ(m.attributes[road].valueType, ValueType::entity(loc));
  EXPECT_TRUE(m.attributes[via].isSet);
  EXPECT_EQ(m.attributes[via].valueType, ValueType::integer());
  EXPECT_TRUE(m.attributes[fixed].isStatic);  // no action changes it
  EXPECT_FALSE(m.attributes[free].isStatic);
  EXPECT_EQ(s.atom(on, world), 0);
  EXPECT_EQ(s.atom(free, l1), 1);
  EXPECT_EQ(s.atom(free, l2), 0);
  EXPECT_TRUE(s.setHas(road, l1, l2));
  EXPECT_FALSE(s.setHas(road, l2, l1));
  const Value n = static_cast<Value>(m.entities.size());
  EXPECT_TRUE(s.setHas(via, l1, l2 * n + l3));
  EXPECT_TRUE(s.setHas(via, l3, l3 * n + l1));
  EXPECT_FALSE(s.setHas(via, l1, l3 * n + l2));
  // The action's effects, through the packing function.
  auto r = planFirst(p);
  ASSERT_TRUE(r.plan);
  EXPECT_TRUE(verify(p, *r.plan).valid);
}

TEST(HddlPredicates, ArityAndNameErrors) {
  const char* problem =
      "(define (problem p) (:domain arity) (:objects l1 l2 l3 - loc) (:init (road l1)))";
  EXPECT_EQ(firstError(kArityDomain, problem),
            "problem.hddl:1:70: error: predicate 'road' takes 2 arguments, 1 given");
  EXPECT_EQ(
      firstError(kArityDomain,
                 "(define (problem p) (:domain arity) (:objects l1 - loc) (:init (nope l1)))"),
      "problem.hddl:1:64: error: unknown predicate 'nope'");
  EXPECT_EQ(
      firstError(kArityDomain,
                 "(define (problem p) (:domain arity) (:objects l1 - loc) (:init (free l9)))"),
      "problem.hddl:1:70: error: unknown object 'l9'");
}

// ------------------------------------------------------------------ conditions

// A domain whose single action's precondition is `formula`, run from `init`.
bool holds(const std::string& formula, const std::string& init, bool inMethod = false) {
  std::string domain =
      R"((define (domain cond) (:requirements :typing :negative-preconditions :equality
      :disjunctive-preconditions :existential-preconditions :universal-preconditions)
    (:types obj) (:constants a b c - obj)
    (:predicates (p ?x - obj) (q ?x - obj) (r ?x ?y - obj) (s ?x ?y ?z - obj) (flag))
    (:task t :parameters ())
    (:method m :parameters () :task (t) )" +
      std::string(inMethod ? ":precondition " + formula : "") + R"( :ordered-subtasks (probe))
    (:action probe :parameters () :precondition )" +
      (inMethod ? std::string("()") : formula) + " :effect ()))";
  std::string problem =
      "(define (problem pc) (:domain cond) (:htn :ordered-subtasks (t)) (:init " + init + "))";
  auto p = load(domain, problem);
  return planFirst(p).plan.has_value();
}

TEST(HddlConditions, Connectives) {
  for (bool inMethod : {false, true}) {
    SCOPED_TRACE(inMethod ? "method precondition" : "action precondition");
    EXPECT_TRUE(holds("(and (p a) (not (p b)))", "(p a)", inMethod));
    EXPECT_FALSE(holds("(and (p a) (not (p b)))", "(p a) (p b)", inMethod));
    EXPECT_TRUE(holds("(or (p b) (q a))", "(q a)", inMethod));
    EXPECT_FALSE(holds("(or (p b) (q a))", "(p a)", inMethod));
    EXPECT_FALSE(holds("(or)", "", inMethod));
    EXPECT_TRUE(holds("(and)", "", inMethod));
    EXPECT_TRUE(holds("()", "", inMethod));
    EXPECT_TRUE(holds("(imply (p a) (q a))", "", inMethod));
    EXPECT_TRUE(holds("(imply (p a) (q a))", "(p a) (q a)", inMethod));
    EXPECT_FALSE(holds("(imply (p a) (q a))", "(p a)", inMethod));
    EXPECT_TRUE(holds("(flag)", "(flag)", inMethod));
    EXPECT_FALSE(holds("(flag)", "", inMethod));
    EXPECT_TRUE(holds("(and (= a a) (not (= a b)))", "", inMethod));
    EXPECT_TRUE(holds("(r a b)", "(r a b)", inMethod));
    EXPECT_FALSE(holds("(r b a)", "(r a b)", inMethod));
    EXPECT_TRUE(holds("(and (s a b c) (not (s a c b)))", "(s a b c)", inMethod));
  }
}

TEST(HddlConditions, Quantifiers) {
  EXPECT_TRUE(holds("(forall (?x - obj) (p ?x))", "(p a) (p b) (p c)"));
  EXPECT_FALSE(holds("(forall (?x - obj) (p ?x))", "(p a) (p c)"));
  EXPECT_TRUE(holds("(exists (?x - obj) (and (p ?x) (q ?x)))", "(p a) (q b) (p c) (q c)"));
  EXPECT_FALSE(holds("(exists (?x - obj) (and (p ?x) (q ?x)))", "(p a) (q b)"));
  EXPECT_TRUE(
      holds("(forall (?x ?y - obj) (imply (r ?x ?y) (r ?y ?x)))", "(r a b) (r b a) (r c c)"));
  EXPECT_FALSE(holds("(forall (?x ?y - obj) (imply (r ?x ?y) (r ?y ?x)))", "(r a b)"));
  EXPECT_TRUE(
      holds("(exists (?x - obj) (forall (?y - obj) (r ?x ?y)))", "(r b a) (r b b) (r b c)"));
  EXPECT_TRUE(holds("(forall (?x - obj) (or (= ?x a) (not (p ?x))))", "(p a)", true));
  EXPECT_FALSE(holds("(forall (?x - obj) (or (= ?x a) (not (p ?x))))", "(p a) (p b)", true));
}

// ------------------------------------------------------------------ effects

// Applies `effect` from `init`, then tests `after`.
bool holdsAfter(const std::string& effect, const std::string& init, const std::string& after) {
  std::string domain = R"((define (domain eff) (:requirements :typing :conditional-effects)
    (:types obj) (:constants a b c - obj)
    (:predicates (p ?x - obj) (q ?x - obj) (r ?x ?y - obj) (s ?x ?y ?z - obj) (flag))
    (:task t :parameters ())
    (:method m :parameters () :task (t) :ordered-subtasks (and (act a b) (probe)))
    (:action act :parameters (?x ?y - obj) :effect )" +
                       effect + R"()
    (:action probe :parameters () :precondition )" +
                       after + " :effect ()))";
  std::string problem =
      "(define (problem pe) (:domain eff) (:htn :ordered-subtasks (t)) (:init " + init + "))";
  auto p = load(domain, problem);
  auto r = planFirst(p);
  if (r.plan) {
    EXPECT_TRUE(verify(p, *r.plan).valid);
  }
  return r.plan.has_value();
}

TEST(HddlEffects, DeletesBeforeAddsSoAddWins) {
  EXPECT_TRUE(holdsAfter("(and (p ?x) (not (p ?x)))", "", "(p a)"));
  EXPECT_TRUE(holdsAfter("(and (r ?x ?y) (not (r ?x ?y)))", "", "(r a b)"));
  EXPECT_TRUE(holdsAfter("(and (s ?x ?y ?x) (not (s ?x ?y ?x)))", "", "(s a b a)"));
  EXPECT_TRUE(holdsAfter("(and (flag) (not (flag)))", "", "(flag)"));
  EXPECT_TRUE(holdsAfter("(not (p ?x))", "(p a) (p b)", "(and (not (p a)) (p b))"));
  EXPECT_TRUE(
      holdsAfter("(and (not (r ?x ?y)) (r ?y ?x))", "(r a b)", "(and (not (r a b)) (r b a))"));
  EXPECT_TRUE(
      holdsAfter("(not (s ?x ?y c))", "(s a b c) (s a c b)", "(and (not (s a b c)) (s a c b))"));
  EXPECT_TRUE(holdsAfter("()", "(p a)", "(p a)"));
}

TEST(HddlEffects, ForallAndWhen) {
  EXPECT_TRUE(holdsAfter("(forall (?z - obj) (p ?z))", "", "(and (p a) (p b) (p c))"));
  EXPECT_TRUE(holdsAfter("(forall (?z - obj) (not (r ?x ?z)))", "(r a a) (r a c) (r b c)",
                         "(and (not (r a a)) (not (r a c)) (r b c))"));
  EXPECT_TRUE(
      holdsAfter("(forall (?u ?v - obj) (r ?u ?v))", "", "(forall (?i ?j - obj) (r ?i ?j))"));
  EXPECT_TRUE(holdsAfter("(when (q ?x) (p ?y))", "(q a)", "(p b)"));
  EXPECT_TRUE(holdsAfter("(when (q ?x) (p ?y))", "", "(not (p b))"));
  EXPECT_TRUE(holdsAfter("(forall (?z - obj) (when (q ?z) (and (p ?z) (not (flag)))))",
                         "(q b) (flag)", "(and (not (p a)) (p b) (not (p c)) (not (flag)))"));
  // A condition reading what the action changes would see a half-applied state: refused.
  std::string domain = R"((define (domain eff) (:types obj) (:predicates (p ?x - obj) (q ?x - obj))
    (:action act :parameters (?x - obj) :effect (and (not (p ?x)) (when (p ?x) (q ?x))))))";
  EXPECT_EQ(firstError(domain, "(define (problem pe) (:domain eff))"),
            "domain.hddl:2:67: error: a conditional effect of 'act' reads 'p', which the action "
            "also changes: "
            "not supported");
}

// ------------------------------------------------------------------ methods

const char* kTransport =
    R"((define (domain tr) (:requirements :typing :hierarchy :method-preconditions)
  (:types truck package - locatable location)
  (:constants depot - location)
  (:predicates (at ?x - locatable ?l - location) (road ?a ?b - location) (in ?p - package ?t - truck)
               (open ?l - location))
  (:task deliver :parameters (?p - package ?l - location))
  (:task go :parameters (?t - truck ?l - location))
  (:task visit :parameters (?a ?b - location))
  (:task never :parameters (?p - package))
  (:method m-deliver
    :parameters (?p - package ?l - location ?from - location ?t - truck ?spare - location)
    :task (deliver ?p ?l)
    :precondition (and (open ?l) (at ?p ?from) (at ?t ?from) (not (= ?from ?l)))
    :ordered-subtasks (and (load ?t ?p ?from) (go ?t ?l) (unload ?t ?p ?l) (never-mind ?p)))
  (:method m-there :parameters (?p - package ?l - location) :task (deliver ?p ?l)
    :precondition (at ?p ?l) :ordered-subtasks ())
  (:method m-go :parameters (?t - truck ?from ?to - location) :task (go ?t ?to)
    :precondition (and (at ?t ?from) (road ?from ?to))
    :ordered-subtasks (drive ?t ?from ?to))
  (:method m-same :parameters (?a - location) :task (visit ?a ?a) :ordered-subtasks ())
  (:method m-depot :parameters (?b - location) :task (visit depot ?b) :ordered-subtasks ())
  (:method m-never :parameters (?p - package) :task (never ?p) :ordered-subtasks (never ?p))
  (:action load :parameters (?t - truck ?p - package ?l - location)
    :precondition (and (at ?t ?l) (at ?p ?l)) :effect (and (not (at ?p ?l)) (in ?p ?t)))
  (:action unload :parameters (?t - truck ?p - package ?l - location)
    :precondition (and (at ?t ?l) (in ?p ?t)) :effect (and (not (in ?p ?t)) (at ?p ?l)))
  (:action drive :parameters (?t - truck ?a ?b - location)
    :precondition (and (at ?t ?a) (road ?a ?b)) :effect (and (not (at ?t ?a)) (at ?t ?b)))
  (:action never-mind :parameters (?p - package) :effect ()))
)";

const char* kTransportProblem = R"((define (problem tr1) (:domain tr)
  (:objects t1 - truck p1 p2 - package l1 l2 - location)
  (:htn :parameters () :subtasks (and (task1 (deliver p2 l1)) (task0 (deliver p1 l2)))
        :ordering (and (< task0 task1)))
  (:init (at t1 l1) (at p1 l1) (at p2 l1) (road l1 l2) (road l2 l1) (open l1) (open l2))
  (:goal (and (at p1 l2))))
)";

TEST(HddlMethods, ExtraParametersBecomeBindingsWithTheirConjuncts) {
  auto t = translate(kTransport, kTransportProblem);
  const ast::MethodDecl* deliver = nullptr;
  for (const auto& md : t.program.methods)
    if (md.name == "deliver" && md.decompositions[0].name == "m-deliver") deliver = &md;
  ASSERT_NE(deliver, nullptr);
  ASSERT_EQ(deliver->params.size(), 2u);
  EXPECT_EQ(deliver->params[0].name, "?p");
  EXPECT_EQ(deliver->params[1].name, "?l");
  const ast::Decomposition& d = deliver->decompositions[0];
  EXPECT_EQ(d.preconditions.size(), 1u);  // (open ?l): only the task's parameters
  ASSERT_EQ(d.bindings.size(), 3u);       // in declaration order
  EXPECT_EQ(d.bindings[0].var, "?from");
  EXPECT_EQ(d.bindings[0].condition.size(), 2u);  // (at ?p ?from), (not (= ?from ?l))
  EXPECT_EQ(d.bindings[1].var, "?t");
  EXPECT_EQ(d.bindings[1].condition.size(), 1u);  // (at ?t ?from)
  EXPECT_EQ(d.bindings[1].kind, ast::Binding::Kind::Select);
  EXPECT_EQ(d.bindings[2].var, "?spare");  // mentioned nowhere: its first candidate will do
  EXPECT_EQ(d.bindings[2].kind, ast::Binding::Kind::SelectOnce);
  ASSERT_EQ(d.tasks.size(), 4u);
  EXPECT_EQ(d.tasks[1].after.size(), 1u);
  // The problem's network, in the order the constraints give; the state goal comes last.
  ASSERT_EQ(t.goal.size(), 3u);
  EXPECT_EQ(t.goal[0].name, "deliver");
  EXPECT_EQ(t.goal[0].args, (std::vector<std::string>{"p1", "l2"}));
  EXPECT_EQ(t.goal[1].args, (std::vector<std::string>{"p2", "l1"}));
  EXPECT_EQ(t.goal[2].name, "__goal");
}

TEST(HddlMethods, PlanTreeAndIpcOutput) {
  auto p = load(kTransport, kTransportProblem);
  auto r = planFirst(p);
  ASSERT_TRUE(r.plan) << statusName(r.status);
  EXPECT_EQ(actionsOf(p, r), "load t1 p1 l1; drive t1 l1 l2; unload t1 p1 l2; never-mind p1");
  EXPECT_TRUE(verify(p, *r.plan).valid) << verify(p, *r.plan).violation;
  EXPECT_EQ(planToIpc(*p.model, *r.plan),
            "==>\n"
            "0 load t1 p1 l1\n"
            "1 drive t1 l1 l2\n"
            "2 unload t1 p1 l2\n"
            "3 never-mind p1\n"
            "root 4 6\n"
            "4 deliver p1 l2 -> m-deliver 0 5 2 3\n"
            "5 go t1 l2 -> m-go 1\n"
            "6 deliver p2 l1 -> m-there\n"
            "<==\n");
  nlohmann::json j = planToJson(*p.model, *r.plan);
  bool named = false;
  for (const auto& n : j["tree"]["nodes"])
    if (n.contains("method_name") && n["method_name"] == "m-go") named = true;
  EXPECT_TRUE(named);
}

TEST(HddlMethods, HeadConstantsRepeatedVariablesAndTasksWithoutMethods) {
  auto t = translate(kTransport, kTransportProblem);
  for (const auto& md : t.program.methods) {
    if (md.name != "visit") continue;
    ASSERT_EQ(md.params.size(), 2u);
    EXPECT_EQ(md.decompositions[0].preconditions.size(), 1u);  // ?__arg2 == ?a, ?__arg1 == depot
  }
  std::string visitProblem = R"((define (problem v) (:domain tr) (:objects l1 l2 - location)
     (:htn :ordered-subtasks (and (visit l1 l1) (visit depot l2))) (:init)))";
  auto p = load(kTransport, visitProblem);
  auto r = planFirst(p);
  ASSERT_TRUE(r.plan);
  EXPECT_EQ(planToIpc(*p.model, *r.plan),
            "==>\nroot 0 1\n0 visit l1 l1 -> m-same\n1 visit depot l2 -> m-depot\n<==\n");
  auto q = load(kTransport, R"((define (problem v) (:domain tr) (:objects l1 l2 - location)
     (:htn :ordered-subtasks (visit l1 l2)) (:init)))");
  EXPECT_EQ(planFirst(q).status, PlanStatus::NoPlan);
  // A task without methods is declared but cannot be achieved.
  const char* lonely = R"((define (domain d) (:types x) (:task orphan :parameters (?a - x))))";
  auto o =
      load(lonely,
           "(define (problem p) (:domain d) (:objects a - x) (:htn :ordered-subtasks (orphan a)))");
  EXPECT_EQ(planFirst(o).status, PlanStatus::NoPlan);
}

TEST(HddlMethods, MethodsMayNarrowTheTaskParameterTypes) {
  // As in Logistics and Monroe: the only method of `load-into` takes planes, callers pass
  // vehicles; the method applies to planes only.
  const char* domain = R"((define (domain narrow) (:types plane truck - vehicle place)
    (:predicates (at ?v - vehicle ?p - place) (loaded ?v - vehicle))
    (:task load-into :parameters (?v - vehicle))
    (:task serve :parameters (?p - place))
    (:method m-serve :parameters (?p - place ?v - vehicle) :task (serve ?p)
      :precondition (at ?v ?p) :ordered-subtasks (load-into ?v))
    (:method m-load-plane :parameters (?v - plane) :task (load-into ?v) :ordered-subtasks (fill ?v))
    (:action fill :parameters (?v - plane) :effect (loaded ?v))))";
  const char* problem =
      R"((define (problem n) (:domain narrow) (:objects t1 - truck pl1 - plane here - place)
    (:htn :ordered-subtasks (serve here)) (:init (at t1 here) (at pl1 here))))";
  auto p = load(domain, problem);
  auto r = planFirst(p);
  EXPECT_EQ(actionsOf(p, r), "fill pl1");
  ASSERT_TRUE(r.plan);
  EXPECT_TRUE(verify(p, *r.plan).valid) << verify(p, *r.plan).violation;
}

// ------------------------------------------------------------------ ordering and problems

const char* kOrderDomain = R"((define (domain ord)
  (:predicates (did-a) (did-b) (did-c))
  (:task t :parameters ())
  (:method m :parameters () :task (t)
    :subtasks (and (t1 (a)) (t2 (b)) (t3 (c))) :ordering (and (< t3 t1) (< t1 t2)))
  (:task u :parameters ())
  (:method mu :parameters () :task (u) :ordered-tasks (and (b) (a)))
  (:action a :parameters () :effect (did-a))
  (:action b :parameters () :effect (did-b))
  (:action c :parameters () :effect (did-c)))
)";

TEST(HddlOrdering, OrderingConstraintsAndOrderedTasks) {
  auto p =
      load(kOrderDomain,
           "(define (problem o) (:domain ord) (:htn :tasks (and (x (u)) (y (t))) :order (< y x)))");
  EXPECT_EQ(actionsOf(p, planFirst(p)), "c; a; b; b; a");
}

TEST(HddlOrdering, PartialOrderIsRefusedUnlessAllowed) {
  const std::string partialDomain = std::string(kOrderDomain, std::strlen(kOrderDomain) - 2) + R"(
  (:task w :parameters ())
  (:method mw :parameters () :task (w) :subtasks (and (t1 (a)) (t2 (b)) (t3 (c))) :ordering (< t1 t2))))";
  const char* problem = "(define (problem o) (:domain ord) (:htn :ordered-subtasks (w)))";
  EXPECT_EQ(firstError(partialDomain, problem),
            "domain.hddl:12:3: error: partial order is not supported (total-order fragment): "
            "subtasks 't1' and "
            "'t3' of method 'mw' are not ordered");
  HddlOptions partial;
  partial.allowPartialOrder = true;
  auto p = load(partialDomain, problem, partial);
  auto r = planFirst(p);
  ASSERT_TRUE(r.plan);
  EXPECT_EQ(actionsOf(p, r), "a; b; c");
  EXPECT_TRUE(verify(p, *r.plan).valid);
  // The initial network too: it becomes a hidden task.
  const char* partialNet =
      "(define (problem o) (:domain ord) (:htn :subtasks (and (x (a)) (y (b)))))";
  EXPECT_NE(
      firstError(kOrderDomain, partialNet).find("subtasks 'x' and 'y' of the initial task network"),
      std::string::npos);
  auto q = load(kOrderDomain, partialNet, partial);
  auto rq = planFirst(q);
  ASSERT_TRUE(rq.plan);
  EXPECT_EQ(planToIpc(*q.model, *rq.plan), "==>\n0 a\n1 b\nroot 0 1\n<==\n");
}

TEST(HddlOrdering, OrderingErrors) {
  auto domainWith = [](const std::string& method) {
    return "(define (domain ord) (:task t :parameters ()) " + method +
           " (:action a :parameters () :effect ()))";
  };
  const char* problem = "(define (problem o) (:domain ord))";
  EXPECT_EQ(
      firstError(domainWith("(:method m :parameters () :task (t) :subtasks (and (x (a)) (y (a))) "
                            ":ordering (and (< x y) (< y x)))"),
                 problem),
      "domain.hddl:1:47: error: the ordering constraints of method 'm' form a cycle");
  EXPECT_EQ(
      firstError(
          domainWith(
              "(:method m :parameters () :task (t) :subtasks (and (x (a))) :ordering (< x z))"),
          problem),
      "domain.hddl:1:122: error: no subtask is labelled 'z' in method 'm'");
  EXPECT_EQ(
      firstError(domainWith("(:method m :parameters () :task (t) :subtasks (and (x (a)) (x (a))))"),
                 problem),
      "domain.hddl:1:109: error: subtask label 'x' is used twice in method 'm'");
  EXPECT_EQ(
      firstError(domainWith("(:method m :parameters () :task (t) :ordered-subtasks (b))"), problem),
      "domain.hddl:1:101: error: unknown task or action 'b'");
  EXPECT_EQ(
      firstError(domainWith("(:method m :parameters () :task (a) :ordered-subtasks ())"), problem),
      "domain.hddl:1:79: error: 'a' is an action: a method decomposes an abstract task");
}

TEST(HddlProblem, HtnParametersAndStateGoal) {
  // Woodworking-style: the initial network has parameters; they are bound by the search.
  const char* domain = R"((define (domain pick) (:types item)
    (:predicates (good ?i - item) (taken ?i - item))
    (:task take :parameters (?i - item))
    (:method m-take :parameters (?i - item) :task (take ?i) :ordered-subtasks (grab ?i))
    (:action grab :parameters (?i - item) :precondition (good ?i) :effect (taken ?i))))";
  const char* problem = R"((define (problem p) (:domain pick) (:objects i1 i2 i3 - item)
    (:htn :parameters (?x - item) :ordered-subtasks (and (take ?x)))
    (:init (good i2) (good i3))
    (:goal (taken i3))))";
  auto p = load(domain, problem);
  auto r = planFirst(p);
  ASSERT_TRUE(r.plan);
  EXPECT_EQ(actionsOf(p, r), "grab i3");  // i2 is good too, but the state goal wants i3
  EXPECT_TRUE(verify(p, *r.plan).valid);
  EXPECT_EQ(planToIpc(*p.model, *r.plan), "==>\n0 grab i3\nroot 1\n1 take i3 -> m-take 0\n<==\n");
  // An unreachable state goal: no plan.
  auto q = load(domain, R"((define (problem p) (:domain pick) (:objects i1 - item)
    (:htn :ordered-subtasks ()) (:init) (:goal (taken i1))))");
  EXPECT_EQ(planFirst(q).status, PlanStatus::NoPlan);
  // Constraints of the initial network restrict its parameters.
  auto c = load(domain, R"((define (problem p) (:domain pick) (:objects i1 i2 i3 - item)
    (:htn :parameters (?x - item) :ordered-subtasks (take ?x) :constraints (not (= ?x i2)))
    (:init (good i2) (good i3))))");
  EXPECT_EQ(actionsOf(c, planFirst(c)), "grab i3");
}

// ------------------------------------------------------------------ malformed and unsupported
// input

TEST(HddlDiagnostics, UnsupportedFeaturesAreNamed) {
  const char* problem = "(define (problem p) (:domain d))";
  struct Case {
    std::string domain, problem, expected;
  };
  const std::vector<Case> cases = {
      {"(define (domain d) (:durative-action a :parameters ()))", problem,
       "domain.hddl:1:20: error: durative actions (:durative-action) is not supported"},
      {"(define (domain d) (:functions (fuel)))", problem,
       "domain.hddl:1:32: error: numeric fluents other than (total-cost) is not supported"},
      {"(define (domain d) (:derived (p) (q)))", problem,
       "domain.hddl:1:20: error: derived predicates (:derived) is not supported"},
      {"(define (domain d) (:types a - (either b c)))", problem,
       "domain.hddl:1:32: error: union types (either ...) is not supported"},
      {"(define (domain d) (:predicates (p)) (:action a :parameters () :effect (increase (p) 1)))",
       problem, "domain.hddl:1:72: error: numeric effects (increase) are not supported"},
      {"(define (domain d) (:predicates (p)) (:action a :parameters () :precondition (< 1 2)))",
       problem, "domain.hddl:1:78: error: numeric expressions (<) are not supported"},
      {"(define (domain d))", "(define (problem p) (:domain d) (:constraints (and)))",
       "problem.hddl:1:33: error: problem constraints (:constraints) is not supported"},
      {"(define (domain d))", "(define (problem p) (:domain d) (:metric maximize (total-cost)))",
       "problem.hddl:1:33: error: a metric other than (:metric minimize (total-cost)) is not "
       "supported"},
      {"(define (domain d) (:predicates (p)))",
       "(define (problem p) (:domain d) (:init (not (p))))",
       "problem.hddl:1:40: error: negative literals in :init are not needed (everything not listed "
       "is false)"},
      {"(define (domain d))", "(define (problem p) (:domain d) (:init (= (f) 3)))",
       "problem.hddl:1:40: error: numeric fluents in :init are not supported"},
      {"(define (domain d) (:predicates (p)) (:action a :parameters () :precondition (when (p) "
       "(p))))",
       problem, "domain.hddl:1:78: error: 'when' is an effect, not a condition"},
  };
  for (const auto& c : cases) EXPECT_EQ(firstError(c.domain, c.problem), c.expected) << c.domain;
}

TEST(HddlDiagnostics, SemanticErrors) {
  const char* problem = "(define (problem p) (:domain d))";
  struct Case {
    std::string domain, expected;
  };
  const std::vector<Case> cases = {
      {"(define (domain d) (:predicates (__p)))",
       "domain.hddl:1:33: error: names starting with '__' are reserved: '__p'"},
      {"(define (domain d) (:predicates (p) (p)))",
       "domain.hddl:1:37: error: predicate 'p' is declared twice"},
      {"(define (domain d) (:types t) (:predicates (p ?x - u)))",
       "domain.hddl:1:44: error: unknown type 'u'"},
      {"(define (domain d) (:predicates (p ?x)) (:action a :parameters (?x) :precondition (p ?y)))",
       "domain.hddl:1:86: error: unknown variable '?y'"},
      {"(define (domain d) (:predicates (p ?x)) (:action a :parameters (?x) :precondition (p k)))",
       "domain.hddl:1:86: error: unknown constant or object 'k'"},
      {"(define (domain d) (:predicates (p ?x)) (:action a :parameters (x)))",
       "domain.hddl:1:65: error: expected a variable (?name), found 'x'"},
      {"(define (domain d) (:predicates (p ?x)) (:action a :parameters (?x) :precondition p))",
       "domain.hddl:1:83: error: expected a formula in parentheses, found 'p'"},
      {"(define (domain d) (:predicates (p ?x)) (:action a :parameters (?x) :effect (p ?x) :cost "
       "3))",
       "domain.hddl:1:90: error: unknown or unsupported action field ':cost'"},
      {"(define (domain d) (:task t :parameters (?x)) (:method m :parameters () :task (t ?x)))",
       "domain.hddl:1:82: error: variable '?x' of the task is not among the method's :parameters"},
      {"(define (domain d) (:task t :parameters (?x)) (:method m :parameters (?x) :task (t)))",
       "domain.hddl:1:81: error: task 't' takes 1 arguments, 0 given"},
      {"(define (domain d) (:task t :parameters ()) (:method m :parameters ()))",
       "domain.hddl:1:45: error: method 'm' needs a :task such as (deliver ?p ?l)"},
      {"(define (domain d) (:types a b) (:predicates (p ?x - a)) (:action f :parameters (?y - b) "
       ":effect (p ?y)))",
       "domain.hddl:1:101: error: '?y' has type 'b', predicate 'p' expects 'a' (or a subtype)"},
  };
  for (const auto& c : cases) EXPECT_EQ(firstError(c.domain, problem), c.expected) << c.domain;
  std::string deep =
      "(define (domain d) (:predicates (p)) (:action a :parameters () :precondition ";
  for (int i = 0; i < 400; ++i) deep += "(not ";
  deep += "(p)";
  for (int i = 0; i < 400; ++i) deep += ")";
  deep += "))";
  EXPECT_NE(firstError(deep, problem).find("formula nested more than"), std::string::npos);
}

// Every truncation and many corruptions of a valid pair give a model or diagnostics, never a
// crash or another exception.
TEST(HddlDiagnostics, TruncatedAndCorruptedInputNeverCrashes) {
  const std::string domain = kTransport, problem = kTransportProblem;
  auto attempt = [](const std::string& d, const std::string& p) {
    try {
      auto m = load(d, p);
      State s(*m.model);
      SearchOptions o;
      o.mode = SearchMode::First;
      o.nodeLimit = 10000;
      search(*m.model, s, m.goal, o);
    } catch (const DiagnosticError& e) {
      EXPECT_FALSE(e.diagnostics().empty());
      for (const auto& diag : e.diagnostics()) EXPECT_GT(diag.line, 0u) << diag.format();
    }
  };
  for (size_t cut = 0; cut < domain.size(); cut += 7) attempt(domain.substr(0, cut), problem);
  for (size_t cut = 0; cut < problem.size(); cut += 5) attempt(domain, problem.substr(0, cut));
  std::mt19937 rng(7);
  const std::string alphabet = "()?- :ab\x01;\n";
  for (int i = 0; i < 300; ++i) {
    std::string d = domain, p = problem;
    std::string& target = i % 2 ? d : p;
    for (int k = 0; k < 3; ++k) target[rng() % target.size()] = alphabet[rng() % alphabet.size()];
    attempt(d, p);
  }
}

TEST(HddlInputSize, LargeProblemsTranslateInLinearTime) {
  // 400 locations on a grid, ~1600 road facts and 40k `reach` facts: about 2 MB.
  const char* domain = R"((define (domain big) (:types loc)
    (:predicates (road ?a ?b - loc) (reach ?a ?b ?c - loc) (seen ?a - loc))
    (:task t :parameters ()) (:method m :parameters () :task (t) :ordered-subtasks ())))";
  std::string problem = "(define (problem big) (:domain big) (:objects";
  const int n = 400;
  for (int i = 0; i < n; ++i) problem += " loc-" + std::to_string(i);
  problem += " - loc) (:htn :ordered-subtasks (t)) (:init";
  for (int i = 0; i < n; ++i)
    for (int k = 1; k <= 4; ++k)
      problem +=
          " (road loc-" + std::to_string(i) + " loc-" + std::to_string((i * 7 + k) % n) + ")";
  for (int i = 0; i < 40000; ++i)
    problem += "\n  (reach loc-" + std::to_string(i % n) + " loc-" + std::to_string((i / n) % n) +
               " loc-" + std::to_string((i * 13) % n) + ")";
  problem += "))";
  auto start = std::chrono::steady_clock::now();
  auto p = load(domain, problem);
  double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(p.model->entities.size(), static_cast<size_t>(n + 1));
  EXPECT_LT(ms, 5000) << problem.size() << " bytes";
}

// ------------------------------------------------------------------ the --transform list

TEST(HddlTransforms, ListsNamesAndNegations) {
  auto set = [](std::string_view list) {
    HddlOptions o;
    std::string error = setHddlTransforms(o, list);
    return error.empty() ? hddlTransformsText(o) : "error: " + error;
  };
  EXPECT_EQ(set(""), "all");
  EXPECT_EQ(set("all"), "all");
  EXPECT_EQ(set("none"), "none");
  EXPECT_EQ(set("off"), "none");
  EXPECT_EQ(set("pullup"), "pullup");
  EXPECT_EQ(set("reverse-index, order-bindings"), "order-bindings,reverse-index");
  EXPECT_EQ(set("no-pullup"), "order-bindings,reverse-index");
  EXPECT_EQ(set("no-order-bindings,no-reverse-index"), "pullup");
  EXPECT_EQ(set("none,reverse-index"), "reverse-index");
  EXPECT_EQ(set("all,no-pullup,no-reverse-index"), "order-bindings");
  // Read back, the text gives the same options (the benchmark passes it to its children).
  for (std::string_view list : {"all", "none", "pullup,reverse-index", "order-bindings"})
    EXPECT_EQ(set(set(list)), set(list)) << list;
  HddlOptions o;
  o.pullup = false;
  std::string error = setHddlTransforms(o, "reverse-index,pulup");
  EXPECT_NE(error.find("'pulup'"), std::string::npos) << error;
  EXPECT_FALSE(o.pullup);  // unchanged on an error
  EXPECT_TRUE(o.reverseIndex);
  EXPECT_NE(setHddlTransforms(o, "no-all"), "");
}

// ------------------------------------------------------------------ IPC 2020 total-order problems

std::filesystem::path ipcDir() {
  if (const char* env = std::getenv("HATP_IPC2020_DIR")) return env;
  return std::filesystem::path(HATP_SOURCE_DIR) / ".." / "shared" / "benchmarks" /
         "ipc2020-total-order";
}

std::string readFile(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

struct IpcCase {
  const char* domain;
  const char* problem;
  uint32_t depthLimit;
};

class IpcProblems : public ::testing::TestWithParam<IpcCase> {};

TEST_P(IpcProblems, PlansAndVerifies) {
  const IpcCase& c = GetParam();
  std::filesystem::path dir = ipcDir() / c.domain;
  if (!std::filesystem::is_directory(dir)) GTEST_SKIP() << dir << " is not there";
  std::filesystem::path domainFile = dir / "domain.hddl";
  if (!std::filesystem::exists(domainFile))
    domainFile = dir / (std::filesystem::path(c.problem).stem().string() + "-domain.hddl");
  HddlInput in;
  in.domainName = domainFile.string();
  in.domainText = readFile(domainFile);
  in.problemName = (dir / c.problem).string();
  in.problemText = readFile(dir / c.problem);
  HddlProblem p = compileHddl(in);
  SearchResult r = planFirst(p, c.depthLimit);
  // The depth bound may have cut recursive branches on the way (best_before_limit).
  ASSERT_TRUE(r.status == PlanStatus::First || r.status == PlanStatus::BestBeforeLimit)
      << statusName(r.status) << " after " << r.stats.nodes << " nodes";
  ASSERT_TRUE(r.plan);
  VerifyResult v = verify(p, *r.plan);
  EXPECT_TRUE(v.valid) << v.violation;
  // A state goal is checked by the hidden last action; it must be in the verified plan.
  if (in.problemText.find("(:goal") != std::string::npos) {
    ASSERT_FALSE(r.plan->actions.empty());
    EXPECT_EQ(p.model->actions[r.plan->actions.back().action].name, "__goal");
  }
  std::string ipc = planToIpc(*p.model, *r.plan);
  EXPECT_EQ(checkIpcStructure(ipc, in.domainText), "") << ipc;
  EXPECT_EQ(ipc.find("__"), std::string::npos) << ipc;
}

INSTANTIATE_TEST_SUITE_P(
    TotalOrderTrack, IpcProblems,
    ::testing::Values(
        IpcCase{"Barman-BDI", "pfile01.hddl", 1000}, IpcCase{"Blocksworld-GTOHP", "p01.hddl", 1000},
        IpcCase{"Blocksworld-HPDDL", "pfile_005.hddl", 60}, IpcCase{"Childsnack", "p01.hddl", 1000},
        IpcCase{"Depots", "p01.hddl", 1000},
        IpcCase{"Elevator-Learned-ECAI-16", "s01-0.hddl", 1000},
        IpcCase{"Minecraft-Regular", "p-003-003-003-003.hddl", 1000},
        IpcCase{"Monroe-Fully-Observable", "pfile01-p-0092-set-up-shelter-no-pref-tlt.hddl", 1000},
        IpcCase{"Rover-GTOHP", "p01.hddl", 1000}, IpcCase{"Snake", "pb01.snake.hddl", 1000},
        IpcCase{"Towers", "pfile_01.hddl", 1000}),
    [](const ::testing::TestParamInfo<IpcCase>& info) {
      std::string name = info.param.domain;
      for (char& ch : name)
        if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
      return name;
    });

}  // namespace
}  // namespace hatp

// Found by fuzz/targets/hddl_reader.cpp: two methods of one name were accepted, and the IPC
// plan, which names methods, was then ambiguous (it did not verify).
TEST(HddlTranslator, MethodDeclaredTwiceIsAnError) {
  auto read = [](const char* name) {
    std::ifstream in(std::string(HATP_SOURCE_DIR) + "/planner/tests/hddl/" + name);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  EXPECT_EQ(hatp::firstError(read("duplicate-method-domain.hddl"), read("loops-go.hddl")),
            "domain.hddl:16:3: error: method 'go-step' is declared twice (first at line 11)");
}
