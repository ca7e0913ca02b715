// The GeometricPlanner facade: reach (IK + collision-checked solutions), names, world left as is.
#include "hatp/gtp/planner.hpp"

#include <gtest/gtest.h>

#include "gtp_test_util.hpp"

namespace hatp::gtp {
namespace {

std::unique_ptr<GeometricPlanner> library() {
  return GeometricPlanner::fromFile(test::gtpDir() / "scenes/library.json");
}

Eigen::Isometry3d target(double x, double y, double z) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = Eigen::Vector3d(x, y, z);
  return t;
}

TEST(Planner, ReachFindsCollisionFreeArmConfigurations) {
  auto gtp = library();
  const GeometricSnapshot before = gtp->snapshot();
  ReachResult r = gtp->reach("PR2", "right_hand", target(0.7, -0.25, 0.9));
  ASSERT_TRUE(r.ok()) << r.reason;
  EXPECT_EQ(gtp->snapshot(), before);  // nothing moved
  // Applying the solution puts the hand on the target without collisions.
  GeometricWorld& w = gtp->world();
  w.setJoints(0, r.joints);
  EXPECT_LT((w.effectorPose(0, 0).translation() - Eigen::Vector3d(0.7, -0.25, 0.9)).norm(), 1e-4);
  EXPECT_FALSE(gtp->inCollision("PR2"));
}

TEST(Planner, ReachExplainsFailures) {
  auto gtp = library();
  GeometricWorld& w = gtp->world();
  w.setBase(0, Pose2{2.5, -0.75, -1.5708});  // beside table1
  // Inside the table top: every IK solution collides with it.
  IkOptions o;
  o.restarts = 5;
  ReachResult r = gtp->reach("PR2", "right_hand", target(2.5, -1.5, 0.7), o);
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.reason.find("with table1"), std::string::npos) << r.reason;
  // Across the room.
  r = gtp->reach("PR2", "right_hand", target(6, 2, 1));
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.reason.find("out of reach"), std::string::npos) << r.reason;
  EXPECT_THROW(gtp->reach("PR2", "left_hand", target(0, 0, 0)), std::invalid_argument);
  // The human's arms reach too.
  const Eigen::Vector3d shoulder =
      w.linkPose(1, w.agent(1).model->linkIndex("r_upper_arm")).translation();
  Eigen::Isometry3d front = target(shoulder.x() - 0.4, shoulder.y(), shoulder.z() - 0.1);
  IkOptions positionOnly;
  positionOnly.orientation = false;
  r = gtp->reach("H1", "right_hand", front, positionOnly);
  EXPECT_TRUE(r.ok()) << r.reason;
}

}  // namespace
}  // namespace hatp::gtp
