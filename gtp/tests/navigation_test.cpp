// navigate(agent, goal): OMPL SE(2) RRTConnect + simplification in the collision world.
#include "hatp/gtp/navigation.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "gtp_test_util.hpp"
#include "hatp/gtp/planner.hpp"

namespace hatp::gtp {
namespace {

// A 7 x 6 m room; the robot at (0, 0) facing +x.
nlohmann::json room() {
  return {{"bounds", {{"min", {-1.0, -3.0}}, {"max", {6.0, 3.0}}}},
          {"agents", nlohmann::json::array({test::pr2("PR2", 0, 0)})},
          {"furniture", nlohmann::json::array()}};
}

// Every waypoint and the motion between them is collision-free.
void expectValidPath(GeometricWorld& world, int agent, const NavigateResult& r) {
  ASSERT_TRUE(r.ok) << r.reason;
  ASSERT_GE(r.path.size(), 2u);
  for (size_t i = 1; i < r.path.size(); ++i) {
    const Pose2 &a = r.path[i - 1], &b = r.path[i];
    const double d = std::hypot(b.x - a.x, b.y - a.y) + std::abs(wrapAngle(b.theta - a.theta));
    const int steps = std::max(1, int(std::ceil(d / 0.02)));
    for (int k = 0; k <= steps; ++k) {
      const double t = double(k) / steps;
      Pose2 p{a.x + t * (b.x - a.x), a.y + t * (b.y - a.y),
              a.theta + t * wrapAngle(b.theta - a.theta)};
      std::string why;
      ASSERT_TRUE(baseValid(world, agent, p, &why)) << "segment " << i << " t=" << t << ": " << why;
    }
  }
}

TEST(Navigation, FindsAPathAroundAWall) {
  nlohmann::json scene = room();
  scene["furniture"].push_back(test::wall("wall", 2.0, -1.5, 2.0, 1.5));
  auto world = test::makeWorld(scene);
  const GeometricSnapshot before = world->snapshot();
  NavigateOptions o;
  NavigateResult r = navigate(*world, 0, Pose2{4, 0, 0}, o);
  expectValidPath(*world, 0, r);
  EXPECT_NEAR(r.path.front().x, 0, 1e-9);
  EXPECT_NEAR(r.path.back().x, 4, 1e-9);
  EXPECT_NEAR(r.path.back().y, 0, 1e-9);
  // It goes around an end of the wall (the robot is 0.65 m wide).
  double maxAbsY = 0;
  for (const auto& p : r.path) maxAbsY = std::max(maxAbsY, std::abs(p.y));
  EXPECT_GT(maxAbsY, 1.5);
  EXPECT_GT(r.length, 4.5);
  EXPECT_GT(r.checks, 0u);
  // The world is as it was.
  EXPECT_EQ(world->snapshot(), before);
  EXPECT_FALSE(world->agentInCollision(0));
  EXPECT_TRUE(r.toJson()["ok"].get<bool>());
}

TEST(Navigation, IsReproducibleWithASeed) {
  nlohmann::json scene = room();
  scene["furniture"].push_back(test::wall("wall", 2.0, -1.5, 2.0, 1.5));
  auto world = test::makeWorld(scene);
  NavigateOptions o;
  o.seed = 7;
  NavigateResult a = navigate(*world, 0, Pose2{4, 0.5, 1.0}, o);
  NavigateResult b = navigate(*world, 0, Pose2{4, 0.5, 1.0}, o);
  ASSERT_TRUE(a.ok) << a.reason;
  ASSERT_TRUE(b.ok) << b.reason;
  EXPECT_EQ(a.path, b.path);
  EXPECT_EQ(a.checks, b.checks);
}

TEST(Navigation, FailsWhenTheGoalIsEnclosed) {
  nlohmann::json scene = room();
  // A closed 2 x 2 m pen around (4, 0): the goal inside is free but cannot be reached.
  scene["furniture"].push_back(test::wall("north", 3.0, 1.0, 5.0, 1.0));
  scene["furniture"].push_back(test::wall("south", 3.0, -1.0, 5.0, -1.0));
  scene["furniture"].push_back(test::wall("west", 3.0, -1.0, 3.0, 1.0));
  scene["furniture"].push_back(test::wall("east", 5.0, -1.0, 5.0, 1.0));
  auto world = test::makeWorld(scene);
  std::string why;
  ASSERT_TRUE(baseValid(*world, 0, Pose2{4, 0, 0}, &why)) << why;
  NavigateOptions o;
  o.timeLimit = 0.25;
  NavigateResult r = navigate(*world, 0, Pose2{4, 0, 0}, o);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.reason.find("no collision-free path"), std::string::npos) << r.reason;
  EXPECT_TRUE(r.path.empty());
  EXPECT_LT(r.planningSeconds, 1.0);
}

TEST(Navigation, ExplainsGoalsAndStartsInCollision) {
  nlohmann::json scene = room();
  scene["furniture"].push_back(test::box("table", 1.2, 0.8, 0.75, 3, 0, 0.375));
  auto world = test::makeWorld(scene);
  NavigateResult r = navigate(*world, 0, Pose2{3, 0.3, 0});
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.reason.find("goal (3.00, 0.30, 0.00) in collision: PR2/"), std::string::npos)
      << r.reason;
  EXPECT_NE(r.reason.find("with table"), std::string::npos) << r.reason;
  EXPECT_EQ(r.checks, 2u);  // the start and the goal, no planning
  r = navigate(*world, 0, Pose2{9, 0, 0});
  EXPECT_NE(r.reason.find("outside the navigation bounds"), std::string::npos) << r.reason;
  world->setBase(0, Pose2{2.6, 0, 0});
  r = navigate(*world, 0, Pose2{0, 0, 0});
  EXPECT_NE(r.reason.find("start (2.60, 0.00, 0.00) in collision"), std::string::npos) << r.reason;
}

TEST(Navigation, TheOccupancyMapCanBlockTheOnlyRoute) {
  nlohmann::json scene = room();
  // The wall leaves one gap, between y = 1 and the room's edge at y = 3.
  scene["furniture"].push_back(test::wall("wall", 2.0, -3.0, 2.0, 1.0));
  auto world = test::makeWorld(scene);
  NavigateOptions o;
  o.timeLimit = 0.25;
  NavigateResult open = navigate(*world, 0, Pose2{4, 0, 0}, o);
  expectValidPath(*world, 0, open);
  // Something the map saw (not in the scene) now fills the gap.
  world->occupancy().setBox(
      Eigen::AlignedBox3d(Eigen::Vector3d(1.8, 0.9, 0.0), Eigen::Vector3d(2.2, 3.1, 1.0)), true);
  NavigateResult blocked = navigate(*world, 0, Pose2{4, 0, 0}, o);
  EXPECT_FALSE(blocked.ok);
  EXPECT_NE(blocked.reason.find("no collision-free path"), std::string::npos) << blocked.reason;
}

TEST(Navigation, OtherAgentsAreObstacles) {
  nlohmann::json scene = room();
  scene["agents"].push_back(test::human("H", 4, 0));
  auto world = test::makeWorld(scene);
  NavigateResult r = navigate(*world, 0, Pose2{4.2, 0, 0});
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.reason.find("with H/"), std::string::npos) << r.reason;
  r = navigate(*world, 0, Pose2{4, 1.2, 0});
  expectValidPath(*world, 0, r);
}

TEST(Navigation, ToNamedLocationsThroughTheFacade) {
  nlohmann::json scene = room();
  scene["furniture"].push_back(test::wall("wall", 2.0, -1.5, 2.0, 1.5));
  scene["locations"] = {
      {{"name", "dock"}, {"pose", {{"x", 4}, {"y", -2}, {"theta", 1.57}}}},
      {{"name", "lounge"}, {"region", {{"min", {4.0, 1.0}}, {"max", {5.0, 2.0}}}}}};
  GeometricPlanner gtp(parseScene(scene, test::options()));
  NavigateResult r = gtp.navigate("PR2", "dock");
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_NEAR(r.path.back().x, 4, 1e-12);
  EXPECT_NEAR(r.path.back().y, -2, 1e-12);
  EXPECT_NEAR(r.path.back().theta, 1.57, 1e-12);
  r = gtp.navigateAndApply("PR2", "lounge");
  ASSERT_TRUE(r.ok) << r.reason;
  const Pose2 end = gtp.world().agent(0).base;
  EXPECT_GE(end.x, 4.0);
  EXPECT_LE(end.x, 5.0);
  EXPECT_GE(end.y, 1.0);
  EXPECT_LE(end.y, 2.0);
  EXPECT_THROW(gtp.navigate("R9", "dock"), std::invalid_argument);
  EXPECT_THROW(gtp.navigate("PR2", "mars"), std::invalid_argument);
}

}  // namespace
}  // namespace hatp::gtp
