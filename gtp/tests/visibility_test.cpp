// canSee: rays against Bullet bodies and the occupancy map.
#include "hatp/gtp/visibility.hpp"

#include <gtest/gtest.h>

#include "gtp_test_util.hpp"
#include "hatp/gtp/planner.hpp"

namespace hatp::gtp {
namespace {

// The robot at the origin, a book on a small table 2 m ahead, a human beyond it.
nlohmann::json scene() {
  return {{"agents", {test::pr2("PR2", 0, 0), test::human("H", 4, 0, 3.14159)}},
          {"furniture", nlohmann::json::array({test::box("table", 0.6, 0.6, 0.75, 2, 0, 0.375)})},
          {"objects", nlohmann::json::array({test::box("book", 0.22, 0.15, 0.04, 2, 0, 0.77)})}};
}

TEST(Visibility, SeesAnObjectInTheOpen) {
  auto w = test::makeWorld(scene());
  VisibilityResult r = canSee(*w, w->requireAgent("PR2"), w->requireObject("book"));
  EXPECT_TRUE(r.visible) << r.reason;
  EXPECT_EQ(r.rays, 9);
  EXPECT_GT(r.fraction, 0.5);  // the table hides the bottom corners only
  EXPECT_GT(r.eye.z(), 1.2);
  r = canSee(*w, w->requireAgent("H"), w->requireObject("book"));
  EXPECT_TRUE(r.visible) << r.reason;
}

TEST(Visibility, AWallBlocksTheView) {
  nlohmann::json s = scene();
  s["furniture"].push_back(test::wall("wall", 1.0, -1.0, 1.0, 1.0));
  auto w = test::makeWorld(s);
  VisibilityResult r = canSee(*w, 0, w->requireObject("book"));
  EXPECT_FALSE(r.visible);
  EXPECT_EQ(r.fraction, 0);
  EXPECT_EQ(r.blocker, "wall");
  EXPECT_NE(r.reason.find("'PR2' cannot see 'book': 0 of 9 rays clear, blocked by wall"),
            std::string::npos)
      << r.reason;
  // The human on the other side still sees it.
  EXPECT_TRUE(canSee(*w, 1, w->requireObject("book")).visible);
}

TEST(Visibility, OccupiedVoxelsBlockTheView) {
  auto w = test::makeWorld(scene());
  w->occupancy().setBox(
      Eigen::AlignedBox3d(Eigen::Vector3d(0.9, -1, 0), Eigen::Vector3d(1.1, 1, 2.2)), true);
  VisibilityResult r = canSee(*w, 0, w->requireObject("book"));
  EXPECT_FALSE(r.visible);
  EXPECT_EQ(r.blocker, "occupancy map");
  VisibilityOptions noMap;
  noMap.useOccupancy = false;
  EXPECT_TRUE(canSee(*w, 0, w->requireObject("book"), noMap).visible);
  std::string blocker;
  EXPECT_FALSE(lineOfSight(*w, 0, Eigen::Vector3d(2, 0, 0.8), -1, true, &blocker));
  EXPECT_EQ(blocker, "occupancy map");
  EXPECT_TRUE(lineOfSight(*w, 0, Eigen::Vector3d(0.5, 0, 0.8)));
}

TEST(Visibility, TheObjectsOwnVoxelsDoNotHideIt) {
  auto w = test::makeWorld(scene());
  // A sensed map holds the book itself (and a little around it).
  w->occupancy().setBox(
      Eigen::AlignedBox3d(Eigen::Vector3d(1.88, -0.09, 0.74), Eigen::Vector3d(2.12, 0.09, 0.8)),
      true);
  VisibilityResult r = canSee(*w, 0, w->requireObject("book"));
  EXPECT_TRUE(r.visible) << r.reason;
}

TEST(Visibility, FieldOfViewDistanceAndMissingEyes) {
  auto w = test::makeWorld(scene());
  VisibilityOptions cone;
  cone.fieldOfView = 0.6;
  EXPECT_TRUE(canSee(*w, 0, w->requireObject("book"), cone).visible);
  w->setBase(0, Pose2{0, 0, 3.14159});  // looking away
  VisibilityResult r = canSee(*w, 0, w->requireObject("book"), cone);
  EXPECT_FALSE(r.visible);
  EXPECT_NE(r.reason.find("outside the field of view"), std::string::npos) << r.reason;
  EXPECT_TRUE(canSee(*w, 0, w->requireObject("book")).visible);  // may turn its head
  VisibilityOptions near;
  near.maxDistance = 1.0;
  r = canSee(*w, 0, w->requireObject("book"), near);
  EXPECT_FALSE(r.visible);
  EXPECT_NE(r.reason.find("farther than 1 m"), std::string::npos) << r.reason;

  nlohmann::json s = scene();
  s["agents"][0].erase("eye");
  GeometricPlanner gtp(parseScene(s, test::options()));
  r = gtp.canSee("PR2", "book");
  EXPECT_FALSE(r.visible);
  EXPECT_NE(r.reason.find("has no eye"), std::string::npos) << r.reason;
  EXPECT_THROW(gtp.canSee("PR2", "unicorn"), std::invalid_argument);
}

}  // namespace
}  // namespace hatp::gtp
