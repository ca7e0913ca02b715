// The orderings a belief-aware plan relies on (issue 18, defect 2): executed in parallel, an
// unseen move must stay unseen and a seen one seen.
#include "hatp/beliefs/observation_order.hpp"

#include <gmock/gmock.h>

#include <set>

#include "test_util.hpp"

using namespace hatp;
using namespace hatp::beliefs;
using namespace hatp::beliefs::test;

namespace {

// Whether the plan's reported order (its transitive reduction) puts `from` before `to`.
bool ordered(const nlohmann::json& result, uint32_t from, uint32_t to) {
  std::set<uint32_t> reached{from}, frontier{from};
  while (!frontier.empty()) {
    std::set<uint32_t> next;
    for (const auto& e : result["order"])
      if (frontier.count(e[0].get<uint32_t>()) && reached.insert(e[1].get<uint32_t>()).second)
        next.insert(e[1].get<uint32_t>());
    frontier.swap(next);
  }
  return reached.count(to) > 0;
}

size_t observationLinks(const nlohmann::json& result) {
  size_t n = 0;
  for (const auto& l : result["links"]) n += l["kind"] == "observation";
  return n;
}

}  // namespace

// Bob is out while the robot moves the key and the cup (he must not see it: Alice tells him
// where the key is), and comes back after. Nothing in the actions' reads and writes orders his
// return after the moves; the belief reasoning does.
TEST(ObservationOrder, AReturnStaysAfterTheMovesItMustNotSee) {
  Loaded l = load(example("two_humans.hatp"));
  PlanRun aware = plan(l, "Tidy(ALICE, BOB, ROBOT)", true);
  ASSERT_EQ(aware.actions.size(), 7u);
  ASSERT_EQ(aware.actions[3], "Enter(BOB)");
  ASSERT_EQ(aware.actions[2], "MoveObject(ROBOT, CUP, SHELF, TABLE)");
  EXPECT_TRUE(ordered(aware.json, 0, 1));  // Leave(BOB) before the key's move
  EXPECT_TRUE(ordered(aware.json, 1, 3));  // both moves before Enter(BOB)
  EXPECT_TRUE(ordered(aware.json, 2, 3));
  EXPECT_GT(observationLinks(aware.json), 0u);
  // The same plan without belief tracking has no such reason: his return runs beside them.
  PlanRun blind = plan(l, "Tidy(ALICE, BOB, ROBOT)", false);
  ASSERT_GE(blind.actions.size(), 4u);
  ASSERT_EQ(blind.actions[2], aware.actions[2]);
  ASSERT_EQ(blind.actions[3], aware.actions[3]);
  EXPECT_FALSE(ordered(blind.json, 2, 3));
  EXPECT_EQ(observationLinks(blind.json), 0u);
}

// The orderings themselves: each pairs an observable change with a change of who is there,
// through the fact co-presence reads (Agent.at), in plan order.
TEST(ObservationOrder, EachPairsAnObservableChangeWithACopresenceFact) {
  Loaded l = load(example("sally_anne.hatp"));
  PlanRun r = plan(l, "SallyAnne(SALLY, ROBOT, MARBLE, BOX)", true);
  ASSERT_TRUE(r.outcome.result.plan);
  State world(*l.model);
  std::vector<CausalLink> links = observationOrderings(*l.beliefs, world, *r.outcome.result.plan);
  ASSERT_FALSE(links.empty());
  for (const CausalLink& c : links) {
    EXPECT_LT(c.from, c.to);
    EXPECT_EQ(c.kind, CausalLink::Observation);
    EXPECT_EQ(l.model->attributes[c.attr].name, "at");
  }
  // Sally's Leave and Enter bracket the robot's unseen move.
  auto index = [&](const std::string& prefix) {
    for (size_t i = 0; i < r.actions.size(); ++i)
      if (r.actions[i].rfind(prefix, 0) == 0) return static_cast<uint32_t>(i);
    return kNone;
  };
  uint32_t leave = index("Leave"), move = index("MoveObject"), enter = index("Enter");
  ASSERT_NE(move, kNone);
  auto has = [&](uint32_t a, uint32_t b) {
    return std::any_of(links.begin(), links.end(),
                       [&](const CausalLink& c) { return c.from == a && c.to == b; });
  };
  EXPECT_TRUE(has(leave, move));
  EXPECT_TRUE(has(move, enter));
}

// A domain without an observability block has nothing to keep.
TEST(ObservationOrder, NothingWithoutObservability) {
  Loaded l = load(std::string(HATP_SOURCE_DIR) + "/examples/dwr/dwr.hatp",
                  {std::string(HATP_SOURCE_DIR) + "/examples/dwr/problem.hatp"});
  Plan empty;
  EXPECT_TRUE(observationOrderings(*l.beliefs, State(*l.model), empty).empty());
}
