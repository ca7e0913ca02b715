// The reverse index of binary HDDL predicates (HddlOptions::reverseIndex): a binding's conjunct
// `(p ?x A)` with A bound reads `?x >> A.__inv_p`, a hidden set kept in step by :init and by
// mirror effects (also inside forall and when), so that the indexed bindings take ?x's
// candidates from A's set. The plans are those of the untransformed domain.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <optional>
#include <string>

#include "hatp/hddl.hpp"
#include "hatp/hddl_verify.hpp"
#include "hatp/state.hpp"
#include "hatp/streams.hpp"
#include "hddl_test_util.hpp"

namespace hatp {
namespace {

HddlOptions reverseIndex(bool on) {
  HddlOptions o;
  o.reverseIndex = on;
  return o;
}

using hddltest::input;
using hddltest::text;
using hddltest::texts;
using hddltest::transforms;

SearchResult plan(const HddlProblem& p) {
  return hddltest::plan(p, 1'000'000);
}

const ast::Binding& binding(const HddlTranslation& t, const std::string& method,
                            const std::string& var) {
  for (const auto& md : t.program.methods)
    for (const auto& d : md.decompositions)
      if (d.name == method)
        for (const auto& b : d.bindings)
          if (b.var == var) return b;
  throw std::runtime_error("no binding " + var + " in " + method);
}

// The set effects of a list, nested ones included, as `+attr obj value` / `-attr obj value`.
void effectTexts(const ast::EffectList& list, std::string& out) {
  for (const auto& e : list) {
    if (e.kind == ast::Effect::Kind::Add || e.kind == ast::Effect::Kind::Remove)
      out += std::string(out.empty() ? "" : " ") + (e.kind == ast::Effect::Kind::Add ? "+" : "-") +
             e.target->text + " " + text(*e.target->args[0]) + " " + text(*e.value);
    effectTexts(e.thenEffects, out);
    effectTexts(e.elseEffects, out);
  }
}

std::string effects(const HddlTranslation& t, const std::string& action) {
  for (const auto& a : t.program.actions)
    if (a.name == action) {
      std::string s;
      effectTexts(a.effects, s);
      return s;
    }
  throw std::runtime_error("no action " + action);
}

const ast::AttrDecl* attribute(const HddlTranslation& t, const std::string& name) {
  for (const auto& a : t.program.attributes)
    if (a.name == name) return &a;
  return nullptr;
}

size_t facts(const HddlTranslation& t, const std::string& attr) {
  size_t n = 0;
  for (const auto& f : t.program.facts) n += f.attr == attr;
  return n;
}

// `clear-all ?b` unstacks what is on ?b: its ?x, bound by (on ?x ?b) with ?b bound, is the
// predicate's first argument, which a plain SELECT scans. `stack-marked` puts every marked
// block on ?y through forall/when: the second `clear-all a` finds them only through the
// mirrors of those effects. `touch-table`'s ?x comes from the constant `table` and the static
// `fits` (no mirror needed).
const char* kStack =
    R"((define (domain stack) (:requirements :typing :hierarchy :negative-preconditions
                                      :conditional-effects :universal-preconditions)
  (:types block place - obj)
  (:constants table - place)
  (:predicates (on ?x - block ?y - obj) (clear ?x - obj) (marked ?x - block)
               (fits ?x - block ?p - place) (touched ?x - block))
  (:task clear-all :parameters (?b - obj))
  (:task pile :parameters (?y - obj))
  (:task touch-table)
  (:method m-unstack :parameters (?b - obj ?x - block) :task (clear-all ?b)
    :precondition (on ?x ?b)
    :ordered-subtasks (and (clear-all ?x) (to-table ?x ?b) (clear-all ?b)))
  (:method m-clear :parameters (?b - obj) :task (clear-all ?b)
    :precondition (clear ?b) :ordered-subtasks ())
  (:method m-pile :parameters (?y - obj) :task (pile ?y) :ordered-subtasks (stack-marked ?y))
  (:method m-touch :parameters (?x - block) :task (touch-table)
    :precondition (and (fits ?x table) (marked ?x)) :ordered-subtasks (touch ?x))
  (:action to-table :parameters (?x - block ?y - obj)
    :precondition (and (on ?x ?y) (clear ?x))
    :effect (and (not (on ?x ?y)) (on ?x table) (clear ?y)))
  (:action stack-marked :parameters (?y - obj)
    :precondition (clear ?y)
    :effect (and (not (clear ?y))
                 (forall (?z - block) (when (marked ?z) (and (not (on ?z table)) (on ?z ?y))))))
  (:action touch :parameters (?x - block) :precondition (fits ?x table) :effect (touched ?x)))
)";

const char* kStackProblem = R"((define (problem s) (:domain stack)
  (:objects a b c d e - block)
  (:htn :ordered-subtasks (and (touch-table) (clear-all a) (pile a) (clear-all a)))
  (:init (on a table) (on b a) (on c b) (clear c) (on d table) (clear d) (on e table) (clear e)
         (marked d) (marked e) (fits b table) (fits d table) (fits e table)))
)";

TEST(HddlReverseIndex, BindingsReadTheReverseIndexKeptInStepByInitAndMirrorEffects) {
  auto t = translateHddl(input(kStack, kStackProblem));
  EXPECT_EQ(texts(binding(t, "m-unstack", "?x").condition), "(__inv_on ?b ?x)");
  EXPECT_EQ(texts(binding(t, "m-touch", "?x").condition), "(__inv_fits table ?x), (marked ?x)");
  const ast::AttrDecl* inv = attribute(t, "__inv_on");
  ASSERT_NE(inv, nullptr);
  EXPECT_TRUE(inv->isSet);
  EXPECT_FALSE(inv->isStatic);
  EXPECT_EQ(inv->owner, "obj");  // the second argument's type holds the first arguments
  EXPECT_EQ(inv->typeName, "block");
  const ast::AttrDecl* fits = attribute(t, "__inv_fits");
  ASSERT_NE(fits, nullptr);
  EXPECT_TRUE(fits->isStatic);
  EXPECT_EQ(attribute(t, "__inv_clear"), nullptr);  // unary: an atom, no index
  EXPECT_EQ(facts(t, "__inv_on"), facts(t, "on"));
  EXPECT_EQ(facts(t, "__inv_fits"), facts(t, "fits"));
  // Each effect on `on` is followed by its mirror, inside the forall/when too.
  EXPECT_EQ(effects(t, "to-table"), "-on ?x ?y -__inv_on ?y ?x +on ?x table +__inv_on table ?x");
  EXPECT_EQ(effects(t, "stack-marked"),
            "-on ?z table -__inv_on table ?z +on ?z ?y +__inv_on ?y ?z");
  // The pass's counters: two indexed predicates, the four mirror effects above, a mirror per
  // fact of `on` and `fits`; the compiled problem carries them too.
  const HddlReverseIndexStats& stats = t.stats.reverseIndex;
  EXPECT_EQ(stats.predicates, 2u);
  EXPECT_GE(stats.conjuncts, 2u);
  EXPECT_EQ(stats.mirrorEffects, 4u);
  EXPECT_EQ(stats.mirrorFacts, facts(t, "on") + facts(t, "fits"));
  EXPECT_EQ(compileHddl(input(kStack, kStackProblem)).stats.reverseIndex.mirrorFacts,
            stats.mirrorFacts);

  auto plain = translateHddl(input(kStack, kStackProblem), reverseIndex(false));
  EXPECT_EQ(texts(binding(plain, "m-unstack", "?x").condition), "(on ?x ?b)");
  EXPECT_EQ(attribute(plain, "__inv_on"), nullptr);
  EXPECT_EQ(effects(plain, "to-table"), "-on ?x ?y +on ?x table");
  EXPECT_EQ(plain.stats.reverseIndex.predicates, 0u);
  EXPECT_EQ(plain.stats.reverseIndex.mirrorEffects, 0u);
}

TEST(HddlReverseIndex, SamePlanAsWithoutTheTransformationsAndValid) {
  HddlProblem on = compileHddl(input(kStack, kStackProblem));
  HddlProblem off =
      compileHddl(input(kStack, kStackProblem), FunctionRegistry(), transforms(false));
  HddlProblem noIndex =
      compileHddl(input(kStack, kStackProblem), FunctionRegistry(), reverseIndex(false));
  SearchResult a = plan(on), b = plan(off), c = plan(noIndex);
  ASSERT_TRUE(a.plan) << statusName(a.status);
  ASSERT_TRUE(b.plan) << statusName(b.status);
  ASSERT_TRUE(c.plan) << statusName(c.status);
  std::string ipc = planToIpc(*on.model, *a.plan);
  EXPECT_EQ(ipc, planToIpc(*off.model, *b.plan));
  EXPECT_EQ(ipc, planToIpc(*noIndex.model, *c.plan));
  EXPECT_EQ(ipc.find("__"), std::string::npos) << ipc;  // no hidden name in the IPC text
  for (const char* step : {"touch d", "to-table c b", "to-table b a", "stack-marked a",
                           "to-table d a", "to-table e a"})
    EXPECT_NE(ipc.find(step), std::string::npos) << step << "\n" << ipc;
  VerifyResult plainCheck = verifyIpcPlan(*off.model, off.goal, ipc);
  EXPECT_TRUE(plainCheck.valid) << plainCheck.violation;
  VerifyResult own = verifyIpcPlan(*on.model, on.goal, ipc);
  EXPECT_TRUE(own.valid) << own.violation;
  // Only the candidates change (fewer tested), never the nodes.
  EXPECT_EQ(a.stats.nodes, c.stats.nodes);
  // The mirrors' writes are no data cause: the plan's causal links are those without the index.
  State s0(*on.model), s1(*noIndex.model);
  TeamPlan ta = analysePlan(*on.model, s0, *a.plan), tc = analysePlan(*noIndex.model, s1, *c.plan);
  ASSERT_EQ(ta.links.size(), tc.links.size());
  for (size_t i = 0; i < ta.links.size(); ++i)
    EXPECT_EQ(linkAttributeText(*on.model, ta.links[i]),
              linkAttributeText(*noIndex.model, tc.links[i]));
}

TEST(HddlReverseIndex, TheTransformListTurnsItOff) {
  HddlOptions o;
  ASSERT_EQ(setHddlTransforms(o, "no-reverse-index"), "");
  auto t = translateHddl(input(kStack, kStackProblem), o);
  EXPECT_EQ(texts(binding(t, "m-unstack", "?x").condition), "(on ?x ?b)");
  EXPECT_EQ(attribute(t, "__inv_on"), nullptr);
}

// The library reads no environment variable: the variable that once turned the
// transformations off changes nothing.
TEST(HddlReverseIndex, TheEnvironmentChangesNothing) {
  const char* old = std::getenv("HATP_HDDL_TRANSFORMS");
  std::optional<std::string> saved;
  if (old) saved = old;
  setenv("HATP_HDDL_TRANSFORMS", "off", 1);
  auto t = translateHddl(input(kStack, kStackProblem));
  if (saved)
    setenv("HATP_HDDL_TRANSFORMS", saved->c_str(), 1);
  else
    unsetenv("HATP_HDDL_TRANSFORMS");
  EXPECT_EQ(texts(binding(t, "m-unstack", "?x").condition), "(__inv_on ?b ?x)");
  EXPECT_NE(attribute(t, "__inv_on"), nullptr);
}

}  // namespace
}  // namespace hatp
