// Executed actions (a server session's reports): the world and every agent's belief, by the
// observability rules for the tracked agents, fully for the others.
#include "hatp/beliefs/analysis.hpp"
#include "test_util.hpp"

namespace hatp::beliefs::test {
namespace {

struct SallyAnne {
  Loaded l = load(example("sally_anne.hatp"));
  const Model& m = *l.model;
  State world{m};
  State sally = world, robot = world;
  std::map<EntityId, State*> beliefs{{m.findEntity("SALLY"), &sally},
                                     {m.findEntity("ROBOT"), &robot}};
  AttrId on = m.findAttribute(m.findType("Object"), "on");
  Value id(const char* name) const { return static_cast<Value>(m.findEntity(name)); }
  void execute(const BeliefModel* bm, const char* action, std::vector<Value> args) {
    uint32_t a = m.findAction(action);
    args.resize(std::max<size_t>(m.actions[a].frameSize, args.size()), kNull);
    applyExecuted(m, bm, world, beliefs, a, args);
  }
  Value marbleIn(const State& s) const { return s.atom(on, m.findEntity("MARBLE")); }
};

TEST(Executed, TrackedAgentsLearnWhatTheyObserveTheOthersEverything) {
  SallyAnne t;
  t.execute(t.l.beliefs.get(), "Leave", {t.id("SALLY")});
  t.execute(t.l.beliefs.get(), "MoveObject",
            {t.id("ROBOT"), t.id("MARBLE"), t.id("BASKET"), t.id("BOX")});
  EXPECT_EQ(t.marbleIn(t.world), t.id("BOX"));
  EXPECT_EQ(t.marbleIn(t.sally), t.id("BASKET"));  // out of the room: she did not see it
  EXPECT_EQ(t.marbleIn(t.robot), t.id("BOX"));     // not tracked: sees the world
  EXPECT_TRUE(divergences(t.world, t.robot).empty());
  EXPECT_EQ(divergences(t.world, t.sally).size(), 1u);
}

TEST(Executed, WithoutObservabilityEveryAgentSeesTheEffects) {
  SallyAnne t;
  t.execute(nullptr, "Leave", {t.id("SALLY")});
  t.execute(nullptr, "MoveObject", {t.id("ROBOT"), t.id("MARBLE"), t.id("BASKET"), t.id("BOX")});
  EXPECT_EQ(t.marbleIn(t.world), t.id("BOX"));
  EXPECT_EQ(t.marbleIn(t.sally), t.id("BOX"));
  EXPECT_TRUE(divergences(t.world, t.sally).empty());
  EXPECT_TRUE(divergences(t.world, t.robot).empty());
}

TEST(Executed, UndoneThroughTheTrails) {
  SallyAnne t;
  const State world = t.world, sally = t.sally, robot = t.robot;
  size_t w = t.world.mark(), s = t.sally.mark(), r = t.robot.mark();
  t.execute(t.l.beliefs.get(), "MoveObject",
            {t.id("ROBOT"), t.id("MARBLE"), t.id("BASKET"), t.id("BOX")});
  ASSERT_EQ(t.marbleIn(t.sally), t.id("BOX"));  // in the room: she saw it
  t.world.undoTo(w);
  t.sally.undoTo(s);
  t.robot.undoTo(r);
  EXPECT_TRUE(t.world == world);
  EXPECT_TRUE(t.sally == sally);
  EXPECT_TRUE(t.robot == robot);
}

}  // namespace
}  // namespace hatp::beliefs::test
