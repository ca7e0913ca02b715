// SearchTechniques::explainFailures: a search without a plan says where it failed deepest.
#include <gtest/gtest.h>

#include "hatp/social_rules.hpp"
#include "hddl_test_util.hpp"
#include "test_util.hpp"

namespace hatp::test {
namespace {

// A robot fetches a box and drops it in a room: Drop's third precondition (line 20, the
// room must fit the box) is what fails after three actions when the box does not fit.
const char* kDomain = R"(factdatabase {
  define entityType Robot : Agent;
  define entityType Room;
  define entityType Box;
  define entityAttributes Agent { dynamic atom Room at; dynamic atom Box holding; }
  define entityAttributes Room { static set Room next; static set Box fits; }
  define entityAttributes Box { dynamic atom Room in; }
}
HTN {
  action Go(Agent A, Room F, Room T) {
    preconditions { A.at == F; T >> F.next; };
    effects { A.at = T; };
  }
  action Grab(Agent A, Box B) {
    preconditions { A.holding == NULL; B.in == A.at; };
    effects { A.holding = B; B.in = NULL; };
  }
  action Drop(Agent A, Box B, Room R) {
    preconditions { A.holding == B;
      A.at == R; B >> R.fits; };
    effects { A.holding = NULL; B.in = R; };
  }
  method Deliver(Agent A, Box B, Room R) {
    {
      preconditions { B.in != NULL; };
      subtasks {
        S = SELECT(Room, {S == B.in;});
        1: Go(A, A.at, S);
        2: Grab(A, B) > 1;
        3: Go(A, S, R) > 2;
        4: Drop(A, B, R) > 3;
      };
    }
  }
  method Tidy(Agent A, Room R) {
    {
      preconditions { A.at != NULL; };
      subtasks {
        B = SELECT(Box, {B.in == R; B >> R.fits;});
        1: Deliver(A, B, R);
      };
    }
  }
}
)";

const char* kState = R"(R1 = new Robot;
HALL, STORE, KITCHEN = new Room;
BIG, SMALL = new Box;
R1.at = HALL;
HALL.next = {STORE, KITCHEN};
STORE.next = {HALL, KITCHEN};
KITCHEN.next = {HALL, STORE};
KITCHEN.fits = {SMALL};
BIG.in = STORE;
SMALL.in = STORE;
)";

TEST(FailureExplanation, NamesTheDeepestActionPrecondition) {
  auto m = compile(kDomain, kState);
  SearchResult r = plan(*m, "Deliver(R1, BIG, KITCHEN)");
  ASSERT_EQ(r.status, PlanStatus::NoPlan);
  ASSERT_TRUE(r.explanation);
  const FailureExplanation& e = *r.explanation;
  EXPECT_EQ(e.kind, "action_precondition");
  EXPECT_EQ(e.actionsApplied, 3u);
  EXPECT_EQ(e.action, "Drop(R1, BIG, KITCHEN)");
  EXPECT_EQ(e.task, "Deliver(R1, BIG, KITCHEN)");
  EXPECT_EQ(e.method, "Deliver");
  EXPECT_EQ(e.decomposition, 0);
  EXPECT_EQ(e.condition, "B >> R.fits");
  EXPECT_EQ(e.location, "test.hatp:20:18");
  EXPECT_EQ(e.within, (std::vector<std::string>{"Deliver(R1, BIG, KITCHEN)"}));
  EXPECT_NE(e.message.find("Drop(R1, BIG, KITCHEN) in Deliver(R1, BIG, KITCHEN)"),
            std::string::npos)
      << e.message;
  EXPECT_GT(r.stats.failureRecords, 0u);
  // In the JSON result too, and in the listing.
  nlohmann::json j = resultToJson(*m, r);
  EXPECT_EQ(j["explanation"]["condition"], "B >> R.fits");
  EXPECT_EQ(j["explanation"]["location"], "test.hatp:20:18");
  EXPECT_EQ(j["explanation"]["depth"]["actions"], 3);
  EXPECT_EQ(j["explanation"]["bindings"]["B"], "BIG");
  EXPECT_NE(resultToText(*m, r).find("why: deepest failure, after 3 actions: Drop"),
            std::string::npos);
}

TEST(FailureExplanation, NamesAnEmptyBindingWithTheEnclosingTasks) {
  auto m = compile(kDomain, kState + std::string("SMALL.in = KITCHEN;\n"));
  // No box in STORE fits STORE: the SELECT of Tidy has no candidate.
  SearchResult r = plan(*m, "Tidy(R1, STORE)");
  ASSERT_EQ(r.status, PlanStatus::NoPlan);
  ASSERT_TRUE(r.explanation);
  EXPECT_EQ(r.explanation->kind, "binding");
  EXPECT_EQ(r.explanation->task, "Tidy(R1, STORE)");
  EXPECT_EQ(r.explanation->condition, "B = SELECT(Box, {B.in == R; B >> R.fits;})");
  EXPECT_EQ(r.explanation->location, "test.hatp:39:9");
  EXPECT_EQ(r.explanation->actionsApplied, 0u);
}

TEST(FailureExplanation, NamesAMethodPreconditionWithTheTaskArguments) {
  auto m = compile(kDomain, kState + std::string("BIG.in = NULL;\n"));
  SearchResult r = plan(*m, "Deliver(R1, BIG, KITCHEN)");
  ASSERT_TRUE(r.explanation);
  EXPECT_EQ(r.explanation->kind, "method_precondition");
  EXPECT_EQ(r.explanation->condition, "B.in != NULL");
  EXPECT_EQ(r.explanation->location, "test.hatp:25:23");
  EXPECT_EQ(r.explanation->bindings.front(), (std::pair<std::string, std::string>{"A", "R1"}));
}

TEST(FailureExplanation, TheDeepestFailureWinsAcrossGoalTasks) {
  auto m = compile(kDomain, kState);
  // SMALL is delivered (4 actions), then BIG fails at Drop after 4 + 3.
  SearchResult r = plan(*m, "Deliver(R1, SMALL, KITCHEN); Deliver(R1, BIG, KITCHEN)");
  ASSERT_TRUE(r.explanation);
  EXPECT_EQ(r.explanation->actionsApplied, 7u);
  EXPECT_EQ(r.explanation->action, "Drop(R1, BIG, KITCHEN)");
}

TEST(FailureExplanation, OffChangesNothingButTheExplanation) {
  auto m = compile(kDomain, kState);
  std::string goal = "Deliver(R1, SMALL, KITCHEN); Deliver(R1, BIG, KITCHEN)";
  SearchOptions off;
  off.explainFailures = false;
  SearchResult a = plan(*m, goal), b = plan(*m, goal, off);
  EXPECT_TRUE(a.explanation);
  EXPECT_FALSE(b.explanation);
  EXPECT_EQ(b.stats.failureRecords, 0u);
  EXPECT_EQ(a.stats.nodes, b.stats.nodes);
  EXPECT_EQ(a.stats.backtracks, b.stats.backtracks);
  // A plan found: no explanation.
  SearchResult ok = plan(*m, "Deliver(R1, SMALL, KITCHEN)");
  ASSERT_TRUE(ok.plan);
  EXPECT_FALSE(ok.explanation);
  EXPECT_FALSE(resultToJson(*m, ok).contains("explanation"));
}

// The clean table without the shelf in reach: no decomposition of Store applies to the book;
// both failing conjuncts are named, and the bindings are the method's variables (not the
// EXIST's X).
TEST(FailureExplanation, NamesEveryDecompositionThatFailedThere) {
  ModelInput in;
  in.domainName = "cleantable.hatp";
  in.domainText = readSource("examples/cleantable/cleantable.hatp");
  in.states = {{"problem.hatp", readSource("examples/cleantable/problem.hatp")},
               {"noshelf.hatp", "HUMAN1.canReach = {TABLE1, BIN1};"}};
  auto m = compileModel(in, FunctionRegistry());
  SearchResult r = plan(*m, "CleanTable(TABLE1)");
  ASSERT_EQ(r.status, PlanStatus::NoPlan);
  ASSERT_TRUE(r.explanation);
  const FailureExplanation& e = *r.explanation;
  EXPECT_EQ(e.kind, "method_precondition");
  EXPECT_EQ(e.task, "Store(HUMAN1, BOOK1)");
  EXPECT_EQ(e.condition, "EXIST(Bin X, {X == O.storage;}, {X >> A.canReach;})");
  EXPECT_EQ(e.location, "cleantable.hatp:220:9");
  ASSERT_EQ(e.alsoFailed.size(), 1u);
  EXPECT_EQ(e.alsoFailed[0].decomposition, 1);
  EXPECT_EQ(e.alsoFailed[0].condition, "EXIST(Shelf X, {X == O.storage;}, {X >> A.canReach;})");
  EXPECT_EQ(e.alsoFailed[0].location, "cleantable.hatp:230:9");
  EXPECT_EQ(e.bindings,
            (std::vector<std::pair<std::string, std::string>>{{"A", "HUMAN1"}, {"O", "BOOK1"}}));
  // Judged by the domain's hard rules, the deepest failure is the rule that forbids putting
  // the book down for the human, named.
  State state(*m);
  SocialRulesJudge judge(*m, state);
  SearchOptions judged;
  judged.judge = &judge;
  SearchResult j = search(*m, state, compileGoal(*m, "CleanTable(TABLE1)"), judged);
  ASSERT_TRUE(j.explanation);
  EXPECT_EQ(j.explanation->kind, "social_rule");
  EXPECT_EQ(j.explanation->rule, "PutDownForHuman");
}

// HDDL: a method's free variable has no value; the explanation names it, its type and the
// HDDL condition that binds it, at its place in the .hddl file.
TEST(FailureExplanation, NamesAnHddlMethodVariableAndItsCondition) {
  HddlInput in;
  in.domainName = "loops-domain.hddl";
  in.domainText = readSource("planner/tests/hddl/loops-domain.hddl");
  in.problemName = "loops-nogo.hddl";
  in.problemText = readSource("planner/tests/hddl/loops-nogo.hddl");
  HddlProblem p = compileHddl(in);
  SearchResult r = hddltest::plan(p);
  ASSERT_EQ(r.status, PlanStatus::NoPlan);
  ASSERT_TRUE(r.explanation);
  EXPECT_EQ(r.explanation->kind, "binding");
  EXPECT_EQ(r.explanation->decompositionName, "go-step");
  EXPECT_EQ(r.explanation->condition, "?mid = SELECT(place, (road ?from ?mid))");
  EXPECT_EQ(r.explanation->location.rfind("loops-domain.hddl:", 0), 0u) << r.explanation->location;
}

}  // namespace
}  // namespace hatp::test
