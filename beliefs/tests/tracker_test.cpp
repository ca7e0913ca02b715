// The belief tracker inside the search: three-valued preconditions, observation rules,
// situation assessment and the undo trail.
#include <gmock/gmock.h>

#include "test_util.hpp"

namespace hatp::beliefs::test {
namespace {

using ::testing::ElementsAre;

// H does not know where T is (unknown) but knows the door is open.
const char* kDomain = R"(factdatabase {
  define entityType Human : Agent;
  define entityType Robot : Agent;
  define entityType Place, Thing;
  define entityAttributes Agent { dynamic atom Place at; }
  define entityAttributes Thing { dynamic atom Place on; dynamic set Place marks; }
  define entityAttributes Place { dynamic atom bool open; }
  A, B, C = new Place;
  T = new Thing;
  H = new Human;
  R = new Robot;
  H.at = A;
  R.at = A;
  T.on = B;
  A.open = true;
  T.marks = {A};
}
HTN {
  function near(Agent X, Agent Y) = X.at == Y.at;
  function sees(Agent X, Thing O) = X.at == O.on;
  action NotOnC(Human X, Thing O) { preconditions { O.on != C; }; effects {}; }
  action OnBOrOpen(Human X, Thing O) { preconditions { OR { {O.on == B;} {A.open == true;} }; }; effects {}; }
  action SomewhereOpen(Human X, Thing O) { preconditions { EXIST(Place P, {}, {O.on == P;}); }; effects {}; }
  action Marked(Human X, Thing O) { preconditions { A >> O.marks; }; effects {}; }
  action GoTo(Human X, Place P) { preconditions {}; effects { X.at = P; }; }
  action Shift(Robot X, Thing O, Place P) { preconditions {}; effects { O.on = P; O.marks <<= P; }; }
  method Check(Human X, Thing O) {
    { preconditions {}; subtasks { 1: NotOnC(X, O); }; }
    { preconditions {}; subtasks { 1: OnBOrOpen(X, O); }; }
  }
  method Visit(Human X, Thing O) { { preconditions {}; subtasks { 1: GoTo(X, B); 2: SomewhereOpen(X, O) > 1; }; } }
  method Watch(Human X, Robot Y, Thing O) { { preconditions {}; subtasks { 1: Shift(Y, O, C); 2: SomewhereOpen(X, O) > 1; }; } }
  method Away(Human X, Robot Y, Thing O) { { preconditions {}; subtasks { 1: GoTo(X, C); 2: Shift(Y, O, C) > 1; 3: SomewhereOpen(X, O) > 2; }; } }
}
observability {
  agents { H; };
  copresence near;
  observable Thing.on;
  inferable Thing.on if sees;
}
beliefs { H { unknown T.on, T.marks; }; }
)";

TEST(Tracker, UnknownFactsDoNotHoldInEitherSense) {
  Loaded l = loadText(kDomain);
  for (const char* goal : {"NotOnC(H, T)", "SomewhereOpen(H, T)", "Marked(H, T)"}) {
    EXPECT_TRUE(plan(l, goal, false).outcome.result.plan) << goal;
    PlanRun r = plan(l, goal, true);
    EXPECT_EQ(r.outcome.result.status, PlanStatus::NoPlan) << goal;
  }
  // A disjunction holds when a known disjunct does.
  PlanRun r = plan(l, "Check(H, T)", true);
  ASSERT_TRUE(r.outcome.result.plan);
  EXPECT_THAT(r.actions, ElementsAre("OnBOrOpen(H, T)"));
  EXPECT_EQ(r.outcome.result.status, PlanStatus::Optimal);
}

TEST(Tracker, SituationAssessmentOnArrival) {
  Loaded l = loadText(kDomain);
  PlanRun r = plan(l, "Visit(H, T)", true);
  ASSERT_TRUE(r.outcome.result.plan);
  EXPECT_THAT(r.actions, ElementsAre("GoTo(H, B)", "SomewhereOpen(H, T)"));
  // At B, H sees T: T.on is known from then on; T.marks (not inferable) stays unknown.
  EXPECT_THAT(divergent(r.json, "H", -1), ElementsAre("T.on", "T.marks"));
  EXPECT_THAT(divergent(r.json, "H", 0), ElementsAre("T.marks"));
}

TEST(Tracker, CoPresentAgentsObserveObservableEffectsOnly) {
  Loaded l = loadText(kDomain);
  PlanRun r = plan(l, "Watch(H, R, T)", true);
  ASSERT_TRUE(r.outcome.result.plan);
  // H watched R put T on C (Thing.on is observable), not the marks it left.
  EXPECT_THAT(divergent(r.json, "H", 0), ElementsAre("T.marks"));
  EXPECT_THAT(r.actions, ElementsAre("Shift(R, T, C)", "SomewhereOpen(H, T)"));
  // Away from R, H does not see the shift (and assesses only after its own actions).
  EXPECT_TRUE(plan(l, "Away(H, R, T)", false).outcome.result.plan);
  EXPECT_EQ(plan(l, "Away(H, R, T)", true).outcome.result.status, PlanStatus::NoPlan);
}

// No plan: the explanation names the agent whose beliefs blocked the deepest action, the
// conjunct that fails in them and the fact it does not know.
TEST(Tracker, NoPlanNamesWhoseBeliefsBlockedTheDeepestAction) {
  Loaded l = loadText(kDomain);
  PlanRun r = plan(l, "Away(H, R, T)", true);
  ASSERT_EQ(r.outcome.result.status, PlanStatus::NoPlan);
  ASSERT_TRUE(r.outcome.result.explanation);
  const FailureExplanation& e = *r.outcome.result.explanation;
  EXPECT_EQ(e.kind, "blocked");
  EXPECT_EQ(e.actionsApplied, 2u);
  EXPECT_EQ(e.action, "SomewhereOpen(H, T)");
  EXPECT_EQ(e.task, "Away(H, R, T)");
  EXPECT_EQ(e.agent, "H");
  EXPECT_EQ(e.condition, "EXIST(Place P, {}, {O.on == P;})");
  EXPECT_EQ(e.location, "test.hatp:23:60");
  EXPECT_EQ(e.fact, "T.on");
  EXPECT_EQ(e.believed, "unknown");
  EXPECT_EQ(e.actual, "C");
  EXPECT_NE(e.message.find("not applicable in the beliefs of H"), std::string::npos) << e.message;
  EXPECT_EQ(r.json["explanation"]["agent"], "H");
  // Belief-blind, the same goal has a plan and no explanation.
  PlanRun blind = plan(l, "Away(H, R, T)", false);
  ASSERT_TRUE(blind.outcome.result.plan);
  EXPECT_FALSE(blind.json.contains("explanation"));
}

TEST(Tracker, BacktrackingRestoresTheBeliefs) {
  Loaded l = load(example("sally_anne.hatp"));
  Goal goal = compileGoal(*l.model, "SallyAnne(SALLY, ROBOT, MARBLE, BOX)");
  State state(*l.model);
  BeliefExtension ext(l.beliefs);
  PlanningRequest request;
  request.extensions.push_back(&ext);
  PlanningOutcome out = planForTeam(*l.model, state, goal, std::move(request));
  ASSERT_TRUE(out.result.plan);
  EXPECT_GT(out.result.stats.backtracks, 0u);
  EXPECT_GT(ext.tracker()->stats().blocked, 0u);
  // Every branch explored was undone through the world's trail, beliefs included.
  ASSERT_EQ(ext.tracker()->agents(), 1u);
  EXPECT_TRUE(ext.tracker()->belief(0) == ext.initial()[0]);
  EXPECT_TRUE(state == State(*l.model));
}

TEST(Tracker, SessionBeliefsReplaceTheDomains) {
  Loaded l = loadText(kDomain);
  State world(*l.model);
  State known = world;  // H knows everything
  EntityId h = l.model->findEntity("H");
  PlanRun r = plan(l, "NotOnC(H, T)", true, {{h, &known}});
  ASSERT_TRUE(r.outcome.result.plan);
  EXPECT_THAT(divergent(r.json, "H", -1), ElementsAre());
}

}  // namespace
}  // namespace hatp::beliefs::test

namespace hatp::beliefs::test {
namespace {

// Execution (a server session): the robot's move, seen or not depending on where Sally is.
TEST(Tracker, ExecutedActionsUpdateBeliefsByTheRules) {
  Loaded l = load(example("sally_anne.hatp"));
  const Model& m = *l.model;
  State world(m);
  State sally = world;
  std::map<EntityId, State*> beliefs{{m.findEntity("SALLY"), &sally}};
  auto id = [&](const char* n) { return static_cast<Value>(m.findEntity(n)); };
  std::vector<Value> leave{id("SALLY")};
  ASSERT_TRUE(applyObserved(*l.beliefs, world, beliefs, m.findAction("Leave"), leave));
  std::vector<Value> move{id("ROBOT"), id("MARBLE"), id("BASKET"), id("BOX")};
  ASSERT_TRUE(applyObserved(*l.beliefs, world, beliefs, m.findAction("MoveObject"), move));
  AttrId on = m.findAttribute(m.findType("Object"), "on");
  EXPECT_EQ(world.atom(on, m.findEntity("MARBLE")), id("BOX"));
  EXPECT_EQ(sally.atom(on, m.findEntity("MARBLE")), id("BASKET"));  // she was out
  auto d = divergences(world, sally);
  ASSERT_EQ(d.size(), 1u);
  // Back in the room, her fetching from the box is blocked by her belief.
  std::vector<Value> enter{id("SALLY")};
  ASSERT_TRUE(applyObserved(*l.beliefs, world, beliefs, m.findAction("Enter"), enter));
  std::vector<Value> fetch{id("SALLY"), id("MARBLE"), id("BOX")};
  State before = world;
  EXPECT_FALSE(applyObserved(*l.beliefs, world, beliefs, m.findAction("Fetch"), fetch, false));
  EXPECT_TRUE(world == before);
  std::vector<Value> tell{id("ROBOT"), id("SALLY"), id("MARBLE")};
  ASSERT_TRUE(applyObserved(*l.beliefs, world, beliefs, m.findAction("Tell"), tell));
  EXPECT_TRUE(divergences(world, sally).empty());
}

}  // namespace
}  // namespace hatp::beliefs::test
