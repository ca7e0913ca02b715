// What each agent is told to do, from a plan's order, its streams and the reports so far.
#include "hatp/dds/executor.hpp"

#include <gtest/gtest.h>

using namespace hatp::dds;
using nlohmann::json;

namespace {

// A handover: R picks (0), R and H hand over (1, joint, R acts), H stores (2); R moves (3)
// independently after its pick.
json handoverPlan() {
  return {{"actions",
           {{{"name", "Pick"}, {"args", {"R", "O"}}, {"agents", {"R"}}},
            {{"name", "Give"}, {"args", {"R", "O", "H"}}, {"agents", {"R", "H"}}},
            {{"name", "Store"}, {"args", {"H", "O"}}, {"agents", {"H"}}},
            {{"name", "Move"}, {"args", {"R"}}, {"agents", {"R"}}}}},
          {"order", {{0, 1}, {1, 2}, {1, 3}}},
          {"streams", {{"R", {0, 1, 3}}, {"H", {1, 2}}}}};
}

std::vector<uint32_t> ready(const ExecPlan& p, const std::string& agent, std::vector<bool> done,
                            std::set<uint32_t> started = {},
                            ExecState state = ExecState::Executing) {
  return computeDispatch(p, agent, done, started, state).ready;
}

}  // namespace

TEST(Executor, ParsesOrderAndStreams) {
  auto p = parseExecPlan(handoverPlan());
  ASSERT_EQ(p->actions.size(), 4u);
  EXPECT_EQ(p->actions[1].agents, (std::vector<std::string>{"R", "H"}));
  EXPECT_EQ(p->predecessors[1], (std::vector<uint32_t>{0}));
  EXPECT_EQ(p->predecessors[3], (std::vector<uint32_t>{1}));
  ASSERT_EQ(p->streams.size(), 2u);
}

TEST(Executor, ReadyWhenEveryPredecessorSucceeded) {
  auto p = parseExecPlan(handoverPlan());
  EXPECT_EQ(ready(*p, "R", {false, false, false, false}), (std::vector<uint32_t>{0}));
  EXPECT_TRUE(ready(*p, "H", {false, false, false, false}).empty());
  // After the pick, the joint handover is ready for both participants.
  EXPECT_EQ(ready(*p, "R", {true, false, false, false}), (std::vector<uint32_t>{1}));
  EXPECT_EQ(ready(*p, "H", {true, false, false, false}), (std::vector<uint32_t>{1}));
  // After it, both streams go on in parallel.
  EXPECT_EQ(ready(*p, "R", {true, true, false, false}), (std::vector<uint32_t>{3}));
  EXPECT_EQ(ready(*p, "H", {true, true, false, false}), (std::vector<uint32_t>{2}));
}

TEST(Executor, StartedActionsRunAndAreNotDispatchedAgain) {
  auto p = parseExecPlan(handoverPlan());
  AgentDispatch d =
      computeDispatch(*p, "H", {true, false, false, false}, {1}, ExecState::Executing);
  EXPECT_TRUE(d.ready.empty());
  EXPECT_EQ(d.running, (std::vector<uint32_t>{1}));
  EXPECT_EQ(d.remaining, 2u);
}

TEST(Executor, NothingReadyWhileThePlanIsInvalidOrDone) {
  auto p = parseExecPlan(handoverPlan());
  EXPECT_TRUE(ready(*p, "R", {true, false, false, false}, {}, ExecState::Invalid).empty());
  AgentDispatch d = computeDispatch(*p, "R", {true, true, true, true}, {}, ExecState::Completed);
  EXPECT_TRUE(d.ready.empty());
  EXPECT_EQ(d.remaining, 0u);
}

TEST(Executor, WithoutTeamViewThePlanRunsInItsTotalOrder) {
  json plan = handoverPlan();
  plan.erase("order");
  plan.erase("streams");
  auto p = parseExecPlan(plan);
  // Move (3) now waits for Store (2), H's action.
  EXPECT_TRUE(ready(*p, "R", {true, true, false, false}).empty());
  EXPECT_EQ(ready(*p, "H", {true, true, false, false}), (std::vector<uint32_t>{2}));
  EXPECT_EQ(ready(*p, "R", {true, true, true, false}), (std::vector<uint32_t>{3}));
}

TEST(Executor, MalformedResultGivesAnEmptyPlan) {
  auto p = parseExecPlan(json::object());
  EXPECT_TRUE(p->actions.empty());
  EXPECT_TRUE(computeDispatch(*p, "R", {}, {}, ExecState::Executing).ready.empty());
}
