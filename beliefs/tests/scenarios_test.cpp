// The scenarios, planned the way a user would (planForTeam with the belief extension),
// each asserting the plan's actions and its belief annotations.
#include <gmock/gmock.h>

#include "test_util.hpp"

namespace hatp::beliefs::test {
namespace {

using ::testing::ElementsAre;
using ::testing::IsEmpty;

const char* kSally = "SallyAnne(SALLY, ROBOT, MARBLE, BOX)";

// 1. False belief: Sally leaves, the robot moves the marble, Sally must take it.
TEST(SallyAnne, InformsWhereTheFalseBeliefBlocksHerAction) {
  Loaded l = load(example("sally_anne.hatp"));
  PlanRun r = plan(l, kSally, true);
  ASSERT_EQ(r.outcome.result.status, PlanStatus::Optimal);
  EXPECT_THAT(r.actions,
              ElementsAre("Leave(SALLY)", "MoveObject(ROBOT, MARBLE, BASKET, BOX)", "Enter(SALLY)",
                          "Tell(ROBOT, SALLY, MARBLE)", "Fetch(SALLY, MARBLE, BOX)"));
  EXPECT_EQ(r.outcome.result.plan->cost, 6);
  const auto& actions = r.json.at("actions");
  EXPECT_TRUE(actions[3].value("belief_sync", false));
  EXPECT_TRUE(actions[3].value("inserted", false));
  EXPECT_FALSE(actions[4].value("belief_sync", false));
  EXPECT_EQ(r.json["beliefs"]["sync_actions"], nlohmann::json::array({3}));
  // She believed nothing wrong before the move; after it, the marble's place, which her Fetch
  // needs: the Tell (step 3) corrects it.
  EXPECT_THAT(divergent(r.json, "SALLY", -1), IsEmpty());
  EXPECT_THAT(divergent(r.json, "SALLY", 0), IsEmpty());
  EXPECT_THAT(divergent(r.json, "SALLY", 1), ElementsAre("MARBLE.on"));
  EXPECT_THAT(divergent(r.json, "SALLY", 2), ElementsAre("MARBLE.on"));
  EXPECT_THAT(divergent(r.json, "SALLY", 3), IsEmpty());
  const auto& d = r.json["beliefs"]["steps"][2]["divergences"]["SALLY"][0];
  EXPECT_EQ(d["world"], "BOX");
  EXPECT_EQ(d["belief"], "BASKET");
  EXPECT_EQ(d["matters"], true);
  EXPECT_EQ(d["needed_by"], 4);
  EXPECT_EQ(d["synced_by"], 3);
  EXPECT_THAT(r.json["beliefs"]["blocked"], IsEmpty());
}

TEST(SallyAnne, WithoutBeliefTrackingSheJustFetches) {
  Loaded l = load(example("sally_anne.hatp"));
  PlanRun r = plan(l, kSally, false);
  ASSERT_EQ(r.outcome.result.status, PlanStatus::Optimal);
  EXPECT_THAT(r.actions, ElementsAre("Leave(SALLY)", "MoveObject(ROBOT, MARBLE, BASKET, BOX)",
                                     "Enter(SALLY)", "Fetch(SALLY, MARBLE, BOX)"));
  EXPECT_FALSE(r.json.contains("beliefs"));
  // The analysis of that plan shows where it breaks: Sally's Fetch, on a false belief.
  State world(*l.model);
  auto initial = initialBeliefs(*l.beliefs, world);
  BeliefReport report = analysePlanBeliefs(*l.beliefs, world, initial, *r.outcome.result.plan);
  ASSERT_EQ(report.blocked.size(), 1u);
  EXPECT_EQ(report.blocked[0].first, 3u);
  ASSERT_EQ(report.steps[2][0].size(), 1u);
  EXPECT_TRUE(report.steps[2][0][0].matters);
  EXPECT_EQ(report.steps[2][0][0].neededBy, 3);
}

TEST(SallyAnne, DelayingTheMoveWinsWhenWaitingIsCheaperThanTelling) {
  Loaded l = load(example("sally_anne.hatp"), {}, {"waitCost=1"});
  PlanRun r = plan(l, kSally, true);
  ASSERT_EQ(r.outcome.result.status, PlanStatus::Optimal);
  EXPECT_THAT(r.actions,
              ElementsAre("Leave(SALLY)", "Enter(SALLY)", "WaitFor(ROBOT, SALLY)",
                          "MoveObject(ROBOT, MARBLE, BASKET, BOX)", "Fetch(SALLY, MARBLE, BOX)"));
  EXPECT_THAT(r.json["beliefs"]["sync_actions"], IsEmpty());
  for (int s = -1; s < 5; ++s) EXPECT_THAT(divergent(r.json, "SALLY", s), IsEmpty()) << s;
}

TEST(SallyAnne, BringingItWinsWhenTellingIsDear) {
  Loaded l = load(example("sally_anne.hatp"), {}, {"tellCost=5"});
  PlanRun r = plan(l, kSally, true);
  ASSERT_EQ(r.outcome.result.status, PlanStatus::Optimal);
  // Bring (4) beats Tell (5) + Fetch (1) and waiting (3) + Fetch (1) + move (1).
  EXPECT_THAT(r.actions, ElementsAre("Leave(SALLY)", "MoveObject(ROBOT, MARBLE, BASKET, BOX)",
                                     "Enter(SALLY)", "Bring(ROBOT, SALLY, MARBLE, BOX)"));
  EXPECT_THAT(r.json["beliefs"]["sync_actions"], IsEmpty());
  // Her belief stays false until the marble is in her hand, and no action of hers needs it.
  const auto& d = r.json["beliefs"]["steps"][3]["divergences"]["SALLY"][0];
  EXPECT_EQ(d["entity"], "MARBLE");
  EXPECT_EQ(d["matters"], false);
}

// 2. Opaque and transparent boxes: what goes into an opaque box is not seen.
const char* kStore = "StoreAndGet(HUMAN, ROBOT, CUBE)";

TEST(Boxes, OpaqueBoxNeedsTheRobotToTell) {
  Loaded l = load(example("boxes.hatp"), {example("boxes_opaque.hatp")});
  PlanRun r = plan(l, kStore, true);
  ASSERT_EQ(r.outcome.result.status, PlanStatus::Optimal);
  EXPECT_THAT(r.actions, ElementsAre("PutInBox(ROBOT, CUBE, BOX)", "TellBox(ROBOT, HUMAN, CUBE)",
                                     "TakeFromBox(HUMAN, CUBE, BOX)"));
  EXPECT_EQ(r.json["beliefs"]["sync_actions"], nlohmann::json::array({1}));
  EXPECT_THAT(divergent(r.json, "HUMAN", 0), ElementsAre("CUBE.in"));
  const auto& d = r.json["beliefs"]["steps"][1]["divergences"]["HUMAN"][0];
  EXPECT_EQ(d["world"], "BOX");
  EXPECT_TRUE(d["belief"].is_null());  // NULL: on the table, as far as the human knows
  EXPECT_EQ(d["known"], true);
  EXPECT_EQ(d["needed_by"], 2);
}

TEST(Boxes, TransparentBoxIsSeen) {
  Loaded l = load(example("boxes.hatp"), {example("boxes_transparent.hatp")});
  PlanRun r = plan(l, kStore, true);
  ASSERT_EQ(r.outcome.result.status, PlanStatus::Optimal);
  EXPECT_THAT(r.actions,
              ElementsAre("PutInBox(ROBOT, CUBE, BOX)", "TakeFromBox(HUMAN, CUBE, BOX)"));
  EXPECT_THAT(r.json["beliefs"]["sync_actions"], IsEmpty());
  EXPECT_THAT(divergent(r.json, "HUMAN", 0), IsEmpty());
}

TEST(Boxes, RobotPrefersTheBoxTheHumanCanSeeInto) {
  Loaded l = load(example("boxes.hatp"), {example("boxes_both.hatp")});
  PlanRun without = plan(l, kStore, false);
  ASSERT_TRUE(without.outcome.result.plan);
  // Blind to beliefs, the first box (opaque) is as good as any.
  EXPECT_THAT(without.actions,
              ElementsAre("PutInBox(ROBOT, CUBE, CARTON)", "TakeFromBox(HUMAN, CUBE, CARTON)"));
  PlanRun with = plan(l, kStore, true);
  ASSERT_EQ(with.outcome.result.status, PlanStatus::Optimal);
  EXPECT_THAT(with.actions,
              ElementsAre("PutInBox(ROBOT, CUBE, GLASS)", "TakeFromBox(HUMAN, CUBE, GLASS)"));
  EXPECT_EQ(with.outcome.result.plan->cost, 2);
}

// 3. Two humans, partial observability: one inform, to the one who did not see, about the
// one fact he needs; the other human, who saw it, tells him (cheaper than the robot).
TEST(TwoHumans, InformingOneHumanSuffices) {
  Loaded l = load(example("two_humans.hatp"));
  PlanRun r = plan(l, "Tidy(ALICE, BOB, ROBOT)", true);
  ASSERT_EQ(r.outcome.result.status, PlanStatus::Optimal);
  EXPECT_THAT(r.actions, ElementsAre("Leave(BOB)", "MoveObject(ROBOT, KEY, SHELF, TABLE)",
                                     "MoveObject(ROBOT, CUP, SHELF, TABLE)", "Enter(BOB)",
                                     "Fetch(ALICE, CUP, TABLE)", "HumanTells(ALICE, BOB, KEY)",
                                     "Fetch(BOB, KEY, TABLE)"));
  EXPECT_EQ(r.json["beliefs"]["sync_actions"], nlohmann::json::array({5}));
  // Alice saw everything; Bob missed both moves, but only the key matters to him.
  for (int s = -1; s < 7; ++s) EXPECT_THAT(divergent(r.json, "ALICE", s), IsEmpty()) << s;
  EXPECT_THAT(divergent(r.json, "BOB", 2), ElementsAre("KEY.on", "CUP.on"));
  const auto& bob = r.json["beliefs"]["steps"][3]["divergences"]["BOB"];
  EXPECT_EQ(bob[0]["entity"], "KEY");
  EXPECT_EQ(bob[0]["matters"], true);
  EXPECT_EQ(bob[0]["synced_by"], 5);
  EXPECT_EQ(bob[0]["needed_by"], 6);
  EXPECT_EQ(bob[1]["entity"], "CUP");
  EXPECT_EQ(bob[1]["matters"], false);
  // Alice's Fetch took the cup in front of Bob: he knows where it is now (in her hand).
  EXPECT_THAT(divergent(r.json, "BOB", 4), ElementsAre("KEY.on"));
}

TEST(TwoHumans, TheRobotTellsWhenItIsCheaper) {
  Loaded l = load(example("two_humans.hatp"), {}, {"robotTellCost=0"});
  PlanRun r = plan(l, "Tidy(ALICE, BOB, ROBOT)", true);
  ASSERT_EQ(r.outcome.result.status, PlanStatus::Optimal);
  ASSERT_EQ(r.actions.size(), 7u);
  EXPECT_EQ(r.actions[5], "RobotTells(ROBOT, BOB, KEY)");
}

// 4. No communication needed: the plan has no inform, and the one thing a human does not
// know (Bob, the key) does not matter.
TEST(NoCommunication, NoSpuriousInforms) {
  Loaded l = load(example("two_humans.hatp"));
  PlanRun r = plan(l, "MoveAndFetch(ALICE, ROBOT)", true);
  ASSERT_EQ(r.outcome.result.status, PlanStatus::Optimal);
  EXPECT_THAT(r.actions,
              ElementsAre("MoveObject(ROBOT, CUP, SHELF, TABLE)", "Fetch(ALICE, CUP, TABLE)"));
  EXPECT_THAT(r.json["beliefs"]["sync_actions"], IsEmpty());
  EXPECT_EQ(r.json["beliefs"]["stats"]["blocked_actions"], 0);
  EXPECT_THAT(divergent(r.json, "BOB", -1), ElementsAre("KEY.on"));
  const auto& d = r.json["beliefs"]["steps"][0]["divergences"]["BOB"][0];
  EXPECT_EQ(d["known"], false);
  EXPECT_TRUE(d["belief"].is_null());
  EXPECT_EQ(d["world"], "SHELF");
  EXPECT_EQ(d["matters"], false);
  for (int s = -1; s < 2; ++s) EXPECT_THAT(divergent(r.json, "ALICE", s), IsEmpty()) << s;
}

}  // namespace
}  // namespace hatp::beliefs::test
