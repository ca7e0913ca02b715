// Search techniques added for the IPC total-order track: bodies of more than 64 subtasks,
// deferred bindings, restarts, and the prune counters in the plan statistics.
#include <gtest/gtest.h>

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
  return compileHddl(in);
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
  std::string htn = ":parameters (";
  for (int i = 0; i < 6; ++i) htn += " ?v" + std::to_string(i) + " - obj";
  htn += ") :ordered-subtasks (and";
  for (int i = 0; i < 6; ++i) htn += " (mark ?v" + std::to_string(i) + ")";
  htn += ")";
  HddlProblem p = compile("(tick ?o)", htn, 6);
  SearchOptions on = defaults(), off = defaults();
  off.deferBindings = false;
  off.restartNodes = 0;
  on.restartNodes = 0;
  SearchResult a = plan(p, on), b = plan(p, off);
  expectValid(p, a, 6);
  expectValid(p, b, 6);
  EXPECT_LT(a.stats.nodes * 20, b.stats.nodes) << a.stats.nodes << " vs " << b.stats.nodes;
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

}  // namespace
}  // namespace hatp
