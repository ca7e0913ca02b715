// The Bullet collision world: primitives, margins, occupancy voxels, agents, self-collision.
#include "hatp/gtp/collision.hpp"

#include <gtest/gtest.h>

#include <filesystem>

#include "gtp_test_util.hpp"
#include "hatp/gtp/occupancy.hpp"

namespace hatp::gtp {
namespace {

Eigen::Isometry3d at(double x, double y, double z, double yaw = 0) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = Eigen::Vector3d(x, y, z);
  t.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return t;
}

BodyInfo furniture(const std::string& name) {
  return {BodyKind::Furniture, 0, -1, name};
}

TEST(Collision, PrimitivesCollideOnlyWhenTheyOverlap) {
  CollisionWorld w;
  w.addBody(Shape::box(1, 1, 1), at(0, 0, 0.5), furniture("crate"));
  // Overlapping by 1 cm.
  EXPECT_TRUE(w.checkShape(Shape::box(0.2, 0.2, 0.2), at(0.59, 0, 0.5)));
  // 5 mm apart: within Bullet's contact threshold, but not a collision.
  EXPECT_FALSE(w.checkShape(Shape::box(0.2, 0.2, 0.2), at(0.605, 0, 0.5)));
  // Touching a face exactly (resting on top) does not count either.
  EXPECT_FALSE(w.checkShape(Shape::box(0.2, 0.2, 0.2), at(0, 0, 1.1)));
  EXPECT_TRUE(w.checkShape(Shape::box(0.2, 0.2, 0.2), at(0, 0, 1.09)));
  // Spheres and cylinders.
  EXPECT_TRUE(w.checkShape(Shape::sphere(0.1), at(0.59, 0.3, 0.5)));
  EXPECT_FALSE(w.checkShape(Shape::sphere(0.1), at(0.61, 0.3, 0.5)));
  EXPECT_TRUE(w.checkShape(Shape::cylinder(0.05, 0.4), at(0.3, 0.3, 1.19)));
  EXPECT_FALSE(w.checkShape(Shape::cylinder(0.05, 0.4), at(0.3, 0.3, 1.21)));
  // A box turned 45 degrees reaches farther: its corner is at 0.5 + 0.1 * sqrt(2).
  EXPECT_TRUE(w.checkShape(Shape::box(0.2, 0.2, 0.2), at(0.63, 0, 0.5, M_PI / 4)));
  EXPECT_FALSE(w.checkShape(Shape::box(0.2, 0.2, 0.2), at(0.65, 0, 0.5, M_PI / 4)));
  // Near a box corner (where a 4 cm margin would round it off).
  EXPECT_TRUE(w.checkShape(Shape::sphere(0.05), at(0.53, 0.53, 1.0)));
}

TEST(Collision, ReportsNamesDepthAndHonoursTheQuery) {
  CollisionWorld w;
  BodyId table = w.addBody(Shape::box(1, 1, 0.1), at(0, 0, 0.7), furniture("table"));
  BodyId cup =
      w.addBody(Shape::cylinder(0.04, 0.1), at(0, 0, 0.79), {BodyKind::Object, 1, -1, "cup"});
  CollisionReport r;
  EXPECT_TRUE(w.check(cup, {}, &r));
  ASSERT_EQ(r.contacts.size(), 1u);
  EXPECT_EQ(r.contacts[0].a, cup);
  EXPECT_EQ(r.contacts[0].b, table);
  EXPECT_NEAR(r.contacts[0].distance, -0.01, 2e-3);
  EXPECT_EQ(w.describe(r), "cup with table (1.0 cm deep)");
  CollisionQuery noFurniture;
  noFurniture.furniture = false;
  EXPECT_FALSE(w.check(cup, noFurniture));
  w.allowCollision(cup, table);
  EXPECT_FALSE(w.check(cup));
  w.allowCollision(cup, table, false);
  EXPECT_TRUE(w.check(cup));
  w.setEnabled(table, false);
  EXPECT_FALSE(w.check(cup));
  w.setEnabled(table, true);
  w.setPose(cup, at(0, 0, 0.81));
  EXPECT_FALSE(w.check(cup));
}

TEST(Collision, OccupiedVoxelsTakePartInChecks) {
  auto map = std::make_shared<OccupancyMap>(0.05);
  // An occupied region of 0.5 x 0.5 x 0.5 m.
  map->setBox(Eigen::AlignedBox3d(Eigen::Vector3d(1, 1, 0), Eigen::Vector3d(1.5, 1.5, 0.5)), true);
  EXPECT_TRUE(map->isOccupied(Eigen::Vector3d(1.25, 1.25, 0.25)));
  EXPECT_FALSE(map->isOccupied(Eigen::Vector3d(2, 2, 0.25)));
  CollisionWorld w;
  w.setOccupancy(map);
  EXPECT_GT(w.occupancyBoxCount(), 0u);
  EXPECT_LT(w.occupancyBoxCount(), 1000u);  // pruned into bigger cubes
  Shape probe = Shape::box(0.2, 0.2, 0.2);
  EXPECT_TRUE(w.checkShape(probe, at(1.25, 1.25, 0.25)));  // inside the region
  EXPECT_TRUE(w.checkShape(probe, at(0.95, 1.25, 0.25)));  // overlapping its side
  EXPECT_FALSE(w.checkShape(probe, at(2.0, 2.0, 0.25)));   // well outside
  EXPECT_FALSE(w.checkShape(probe, at(1.25, 1.25, 0.7)));  // above it
  CollisionQuery noVoxels;
  noVoxels.occupancy = false;
  EXPECT_FALSE(w.checkShape(probe, at(1.25, 1.25, 0.25), noVoxels));
  CollisionReport r;
  EXPECT_TRUE(w.checkShape(probe, at(1.25, 1.25, 0.25), {}, &r));
  ASSERT_FALSE(r.contacts.empty());
  EXPECT_EQ(w.info(r.contacts[0].b).name, "occupancy map");

  // Updates are picked up at the next query.
  map->setBox(Eigen::AlignedBox3d(Eigen::Vector3d(1, 1, 0), Eigen::Vector3d(1.5, 1.5, 0.5)), false);
  EXPECT_FALSE(w.checkShape(probe, at(1.25, 1.25, 0.25)));
  EXPECT_EQ(w.occupancyBody(), -1);
  map->setVoxel(Eigen::Vector3d(2.01, 2.01, 0.26), true);
  EXPECT_TRUE(w.checkShape(probe, at(2.0, 2.0, 0.25)));
  EXPECT_EQ(w.occupancyBoxCount(), 1u);
}

TEST(Collision, PointCloudsAndSensorUpdatesFillTheMap) {
  auto map = std::make_shared<OccupancyMap>(0.05);
  // A wall of points at x = 2, seen from the origin.
  std::vector<Eigen::Vector3d> cloud;
  for (double y = -0.5; y <= 0.5; y += 0.02)
    for (double z = 0.0; z <= 1.0; z += 0.02) cloud.emplace_back(2.0, y, z);
  map->insertPointCloud(cloud, Eigen::Vector3d(0, 0, 0.5));
  EXPECT_TRUE(map->isOccupied(Eigen::Vector3d(2.0, 0, 0.5)));
  EXPECT_FALSE(map->isOccupied(Eigen::Vector3d(1.0, 0, 0.5)));  // seen free
  CollisionWorld w;
  w.setOccupancy(map);
  EXPECT_TRUE(w.checkShape(Shape::sphere(0.1), at(2.0, 0, 0.5)));
  EXPECT_FALSE(w.checkShape(Shape::sphere(0.1), at(1.5, 0, 0.5)));
  // Log-odds updates: one hit makes an unknown voxel occupied, misses clear it again.
  Eigen::Vector3d p(3, 3, 0.5);
  map->updateVoxel(p, true);
  EXPECT_TRUE(map->isOccupied(p));
  for (int i = 0; i < 3; ++i) map->updateVoxel(p, false);
  EXPECT_FALSE(map->isOccupied(p));
}

TEST(Collision, OctomapFilesRoundTrip) {
  auto dir = std::filesystem::temp_directory_path() / "hatp_gtp_octomap_test";
  std::filesystem::create_directories(dir);
  OccupancyMap map(0.1);
  map.setBox(Eigen::AlignedBox3d(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.55, 0.35, 0.25)),
             true);
  size_t n = map.occupiedCount();
  ASSERT_GT(n, 0u);
  for (const char* name : {"map.bt", "map.ot"}) {
    SCOPED_TRACE(name);
    map.save(dir / name);
    auto loaded = OccupancyMap::load(dir / name);
    EXPECT_DOUBLE_EQ(loaded->resolution(), 0.1);
    EXPECT_EQ(loaded->occupiedCount(), n);
    EXPECT_TRUE(loaded->isOccupied(Eigen::Vector3d(0.25, 0.15, 0.15)));
  }
  EXPECT_THROW(OccupancyMap::load(dir / "missing.bt"), std::runtime_error);
  EXPECT_THROW(OccupancyMap::load(dir / "map.txt"), std::runtime_error);

  // A scene that loads it.
  nlohmann::json scene = {{"occupancy", {{"file", (dir / "map.bt").string()}}}};
  auto world = test::makeWorld(scene);
  EXPECT_EQ(world->occupancy().occupiedCount(), n);
  EXPECT_TRUE(world->collision().checkShape(Shape::sphere(0.05), at(0.25, 0.15, 0.15)));
  std::filesystem::remove_all(dir);
}

nlohmann::json pr2Scene() {
  return {
      {"agents", nlohmann::json::array({test::pr2("PR2", 0, 0)})},
      {"furniture", nlohmann::json::array({test::box("table", 1.2, 0.8, 0.75, 1.5, 0, 0.375)})}};
}

TEST(Collision, AgentLinksFollowJointsAndBase) {
  auto world = test::makeWorld(pr2Scene());
  const int pr2 = world->requireAgent("PR2");
  std::string why;
  CollisionReport r;
  EXPECT_FALSE(world->agentInCollision(pr2, &r)) << world->collision().describe(r);
  // The arm straight forward at zero reaches x = 0.95 + 0.16 at torso height: over the table
  // (0.9 .. 2.1) but above its top (0.75)?  The arm is at z = 0.84: clear.
  EXPECT_FALSE(world->agentInCollision(pr2));
  // Lowering the torso brings the arm down to z = 0.74: into the table top.
  world->setJoint(pr2, "torso_lift_joint", 0.0);
  r = {};
  EXPECT_TRUE(world->agentInCollision(pr2, &r));
  EXPECT_NE(world->collision().describe(r).find("with table"), std::string::npos)
      << world->collision().describe(r);
  world->setJoint(pr2, "torso_lift_joint", 0.1);
  // Driving the base into the table.
  world->setBase(pr2, Pose2{0.6, 0, 0});
  r = {};
  EXPECT_TRUE(world->agentInCollision(pr2, &r));
  EXPECT_EQ(world->collision().info(r.contacts[0].a).name.substr(0, 4), "PR2/");
  world->setBase(pr2, Pose2{0, 0, M_PI});  // facing away
  EXPECT_FALSE(world->agentInCollision(pr2));
}

TEST(Collision, SelfCollisionIgnoresAdjacentLinksOnly) {
  auto world = test::makeWorld(pr2Scene());
  const int pr2 = world->requireAgent("PR2");
  const Agent& a = world->agent(pr2);
  // In every shipped posture the robot is free of self-collision, though adjacent links
  // overlap (the shoulder sphere and the torso, the elbow and the upper arm).
  world->setJoints(pr2, a.navigationPosture);
  CollisionReport r;
  EXPECT_FALSE(world->agentInCollision(pr2, &r)) << world->collision().describe(r);
  // Arm folded back into the torso: the gripper hits the torso column.
  Eigen::VectorXd q = a.joints;
  const RobotModel& m = *a.model;
  q[m.variableIndex("r_shoulder_pan_joint")] = -2.2;
  q[m.variableIndex("r_shoulder_lift_joint")] = 0.0;
  q[m.variableIndex("r_elbow_flex_joint")] = -2.3;
  q[m.variableIndex("r_upper_arm_roll_joint")] = -1.5;
  world->setJoints(pr2, q);
  r = {};
  CollisionQuery all;
  all.allContacts = true;
  ASSERT_TRUE(world->agentInCollision(pr2, &r, all));
  bool selfContact = false;
  for (const auto& c : r.contacts)
    selfContact = selfContact || (world->collision().info(c.b).kind == BodyKind::AgentLink &&
                                  world->collision().info(c.b).owner == pr2);
  EXPECT_TRUE(selfContact) << world->collision().describe(r, 10);
  CollisionQuery noSelf;
  noSelf.self = false;
  EXPECT_FALSE(world->agentInCollision(pr2, nullptr, noSelf));
}

TEST(Collision, TheHumanModelIsFreeOfSelfCollision) {
  nlohmann::json scene = {{"agents", nlohmann::json::array({test::human("H", 0, 0)})}};
  auto world = test::makeWorld(scene);
  CollisionReport r;
  EXPECT_FALSE(world->agentInCollision(0, &r)) << world->collision().describe(r);
  world->setJoints(0, world->agent(0).model->neutral());  // arms forward
  EXPECT_FALSE(world->agentInCollision(0, &r)) << world->collision().describe(r);
}

TEST(Collision, HeldObjectsFollowTheHandAndDoNotCollideWithIt) {
  nlohmann::json scene = pr2Scene();
  scene["furniture"] = nlohmann::json::array();
  scene["objects"] =
      nlohmann::json::array({test::box("book", 0.04, 0.15, 0.2, 0.90, -0.188, 0.84)});
  auto world = test::makeWorld(scene);
  const int pr2 = 0, book = world->requireObject("book");
  // The book sits across the fingers (the palm spans x = 0.77 .. 0.93).
  CollisionReport r;
  EXPECT_TRUE(world->objectInCollision(book, &r));
  const int gripper = world->agent(pr2).model->linkIndex("r_gripper_tool_frame");
  world->attach(book, pr2, gripper);
  EXPECT_FALSE(world->objectInCollision(book));
  Eigen::Vector3d before = world->object(book).pose.translation();
  const Eigen::Isometry3d grasp =
      world->linkPose(pr2, gripper).inverse() * world->object(book).pose;
  world->setJoint(pr2, "r_shoulder_pan_joint", -0.5);
  Eigen::Vector3d after = world->object(book).pose.translation();
  EXPECT_GT((after - before).norm(), 0.3);
  EXPECT_LT(
      ((world->linkPose(pr2, gripper) * grasp).matrix() - world->object(book).pose.matrix()).norm(),
      1e-9);
  EXPECT_FALSE(world->objectInCollision(book));
  world->detach(book);
  EXPECT_TRUE(world->objectInCollision(book));
}

}  // namespace
}  // namespace hatp::gtp
