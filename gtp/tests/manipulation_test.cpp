// pick, place, give, show, makeAccessible and reach on the library scene and small scenes.
#include "hatp/gtp/manipulation.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "gtp_test_util.hpp"
#include "hatp/gtp/motion.hpp"

namespace hatp::gtp {
namespace {

std::unique_ptr<GeometricWorld> library() {
  return std::make_unique<GeometricWorld>(loadSceneFile(test::gtpDir() / "scenes/library.json"));
}

// The tool point's pose for a chain configuration of an arm path's last waypoint.
Eigen::Isometry3d toolAt(GeometricWorld& w, const ArmPath& p) {
  const Agent& a = w.agent(p.agent);
  Eigen::VectorXd q = a.joints;
  a.effectors[size_t(p.effector)].chain.insert(p.waypoints.back(), q);
  Eigen::VectorXd saved = a.joints;
  w.setJoints(p.agent, q);
  Eigen::Isometry3d t = w.effectorPose(p.agent, p.effector);
  w.setJoints(p.agent, saved);
  return t;
}

TEST(GraspSampling, BoxFacesNarrowEnoughForTheHand) {
  // 0.20 x 0.10 x 0.04 with a 0.12 opening: the hand closes across y (0.10) or z (0.04) from the
  // x faces, across y or z... never across x (0.20).
  auto grasps = sampleGrasps(Shape::box(0.20, 0.10, 0.04), 0.12);
  ASSERT_FALSE(grasps.empty());
  for (const Grasp& g : grasps) {
    const Eigen::Matrix3d r = g.objectToTool.linear();
    EXPECT_NEAR(r.determinant(), 1, 1e-9);
    const Eigen::Vector3d closing = r.col(1);
    EXPECT_LT(std::abs(closing.x()), 1e-9) << "closes across the 0.20 side";
    // The tool point is inside the object, just behind the face it approaches.
    const Eigen::Vector3d p = g.objectToTool.translation();
    EXPECT_LE(std::abs(p.x()), 0.10 + 1e-9);
    EXPECT_LE(std::abs(p.y()), 0.05 + 1e-9);
    EXPECT_LE(std::abs(p.z()), 0.02 + 1e-9);
    const Eigen::Vector3d approach = r.col(0);
    const Eigen::Vector3d face = -approach;  // outward normal of the approached face
    const Eigen::Vector3d h(0.10, 0.05, 0.02);
    EXPECT_NEAR(
        std::abs(face.dot(h.cwiseProduct(face.cwiseAbs()))) - face.cwiseAbs().dot(p.cwiseAbs()),
        0.008, 1e-9);
  }
  int top = 0;
  for (const Grasp& g : grasps) top += g.label == "top";
  EXPECT_GT(top, 0);
  // Narrower hand: nothing fits across 0.10 any more, 0.04 still does.
  for (const Grasp& g : sampleGrasps(Shape::box(0.20, 0.10, 0.04), 0.05))
    EXPECT_NEAR(std::abs(g.objectToTool.linear().col(1).z()), 1, 1e-9);
}

TEST(GraspSampling, CylindersAndSpheres) {
  auto cyl = sampleGrasps(Shape::cylinder(0.04, 0.20), 0.09);
  int side = 0, ends = 0;
  for (const Grasp& g : cyl) {
    const Eigen::Vector3d approach = g.objectToTool.linear().col(0);
    if (std::abs(approach.z()) < 1e-9) {
      ++side;
      // Around the side the hand points at the axis.
      Eigen::Vector3d p = g.objectToTool.translation();
      EXPECT_NEAR(Eigen::Vector2d(p.x(), p.y()).norm(), 0.032, 1e-9);
      EXPECT_NEAR(approach.head<2>().dot(p.head<2>().normalized()), -1, 1e-9);
    } else {
      ++ends;
    }
  }
  EXPECT_EQ(side, 24);
  EXPECT_EQ(ends, 8);
  EXPECT_TRUE(sampleGrasps(Shape::cylinder(0.06, 0.2), 0.09).empty());
  EXPECT_EQ(sampleGrasps(Shape::sphere(0.03), 0.09).size(), 28u);
  EXPECT_TRUE(sampleGrasps(Shape::sphere(0.12), 0.16).empty());
}

TEST(PlacementSampling, StableOnTheSupportInsideItsRegion) {
  auto w = library();
  const int book = w->requireObject("book1"), top = w->supportIndex("table1_top");
  auto poses = samplePlacements(*w, book, top, 30, 7);
  ASSERT_EQ(poses.size(), 30u);
  const Object& table = w->object(w->requireObject("table1"));
  int flat = 0;
  for (const auto& p : poses) {
    const Eigen::Isometry3d local = table.pose.inverse() * p;
    // Some face down: one object axis vertical, the lowest point 0.5 mm above the top.
    const Eigen::Matrix3d r = local.linear();
    double vertical = r.row(2).cwiseAbs().maxCoeff();
    EXPECT_NEAR(vertical, 1, 1e-9);
    const Eigen::Vector3d h = w->object(book).shape.halfExtents();
    double low = 1e9;
    for (int c = 0; c < 8; ++c) {
      Eigen::Vector3d corner((c & 1) ? h.x() : -h.x(), (c & 2) ? h.y() : -h.y(),
                             (c & 4) ? h.z() : -h.z());
      Eigen::Vector3d q = local * corner;
      low = std::min(low, q.z());
      EXPECT_LE(std::abs(q.x()), 0.6 - 0.05 + 1e-9);
      EXPECT_LE(std::abs(q.y()), 0.4 - 0.05 + 1e-9);
    }
    EXPECT_NEAR(low, 0.375 + 0.0005, 1e-9);
    flat += std::abs(r(2, 2)) > 0.99;
  }
  // The face down now (the book lies flat) comes most often.
  EXPECT_GE(flat, 15);
  // Seeded.
  auto again = samplePlacements(*w, book, top, 30, 7);
  EXPECT_TRUE(again[5].isApprox(poses[5]));
  EXPECT_FALSE(samplePlacements(*w, book, top, 30, 8)[5].isApprox(poses[5]));
  // A support too small for the object gives nothing.
  nlohmann::json scene = {
      {"furniture", nlohmann::json::array({test::box("stool", 0.1, 0.1, 0.5, 0, 0, 0.25)})},
      {"objects", nlohmann::json::array({test::box("tray", 0.4, 0.3, 0.02, 1, 1, 0.01)})},
      {"supports", {{{"name", "stool_top"}, {"furniture", "stool"}, {"margin", 0.01}}}}};
  auto small = test::makeWorld(scene);
  EXPECT_TRUE(samplePlacements(*small, small->requireObject("tray"), 0, 10, 1).empty());
}

TEST(Pick, FromTheTableSideWithAllMotions) {
  auto w = library();
  const int pr2 = w->requireAgent("PR2"), book = w->requireObject("book1");
  w->setBase(pr2, *w->locations()[size_t(w->requireLocation("table_side"))].pose);
  const GeometricSnapshot before = w->snapshot();
  TaskResult r = pickTask(*w, pr2, book);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_EQ(w->snapshot(), before) << "the world is left as it was";
  ASSERT_TRUE(r.grasp.has_value());
  ASSERT_GE(r.motions.size(), 4u);
  EXPECT_EQ(r.motions[0].label, "reach");
  EXPECT_EQ(r.motions[1].label, "approach");
  // The approach ends with the tool at the grasp.
  const Eigen::Isometry3d grasp = w->object(book).pose * r.grasp->objectToTool;
  EXPECT_LT((toolAt(*w, r.motions[1]).translation() - grasp.translation()).norm(), 2e-3);
  // Every waypoint of every motion is collision-free.
  for (const ArmPath& m : r.motions)
    for (const auto& q : m.waypoints)
      EXPECT_TRUE(m.label == "approach" ||
                  armStateValid(*w, m.agent, m.effector, q, m.label == "lift" ? -1 : book))
          << m.label;
  applyChanges(*w, r.changes);
  ASSERT_TRUE(w->object(book).heldBy.has_value());
  EXPECT_EQ(w->object(book).heldBy->agent, pr2);
  EXPECT_EQ(w->agent(pr2).joints, w->agent(pr2).navigationPosture);
  EXPECT_FALSE(w->agentInCollision(pr2));
  EXPECT_FALSE(w->objectInCollision(book));
  // Reproducible.
  w->restore(before);
  TaskResult again = pickTask(*w, pr2, book);
  ASSERT_TRUE(again.ok);
  EXPECT_EQ(again.candidate, r.candidate);
  EXPECT_EQ(again.motions[0].waypoints.size(), r.motions[0].waypoints.size());
  EXPECT_TRUE(again.motions[0].waypoints.back().isApprox(r.motions[0].waypoints.back()));
  // The next alternative is another grasp.
  TaskOptions next;
  next.firstCandidate = r.candidate + 1;
  TaskResult other = pickTask(*w, pr2, book, next);
  ASSERT_TRUE(other.ok) << other.reason;
  EXPECT_GT(other.candidate, r.candidate);
}

TEST(Pick, FailuresSayWhy) {
  auto w = library();
  const int pr2 = w->requireAgent("PR2");
  // From the entrance the table is 2.5 m away.
  TaskResult far = pickTask(*w, pr2, w->requireObject("book1"));
  EXPECT_FALSE(far.ok);
  EXPECT_NE(far.reason.find("out of reach"), std::string::npos) << far.reason;
  // The globe (24 cm) is wider than the hand opens.
  TaskResult wide = pickTask(*w, pr2, w->requireObject("globe"));
  EXPECT_FALSE(wide.ok);
  EXPECT_NE(wide.reason.find("no grasp of 'globe' (sphere) fits"), std::string::npos)
      << wide.reason;
  TaskResult furniture = pickTask(*w, pr2, w->requireObject("table1"));
  EXPECT_NE(furniture.reason.find("furniture"), std::string::npos);
}

struct Holding {
  std::unique_ptr<GeometricWorld> world;
  int pr2, book, human;
};

// The PR2 at the table side holding book1 (picked for real).
Holding pr2HoldingBook() {
  Holding h{library(), 0, 0, 0};
  h.pr2 = h.world->requireAgent("PR2");
  h.book = h.world->requireObject("book1");
  h.human = h.world->requireAgent("H1");
  h.world->setBase(h.pr2,
                   *h.world->locations()[size_t(h.world->requireLocation("table_side"))].pose);
  TaskOptions o;
  o.planMotions = false;
  TaskResult r = pickTask(*h.world, h.pr2, h.book, o);
  EXPECT_TRUE(r.ok) << r.reason;
  applyChanges(*h.world, r.changes);
  return h;
}

TEST(Place, OnTheTableTop) {
  Holding h = pr2HoldingBook();
  GeometricWorld& w = *h.world;
  const int top = w.supportIndex("table1_top");
  TaskResult r = placeTask(w, h.pr2, h.book, top);
  ASSERT_TRUE(r.ok) << r.reason;
  ASSERT_TRUE(r.objectPose.has_value());
  applyChanges(w, r.changes);
  EXPECT_FALSE(w.object(h.book).heldBy.has_value());
  EXPECT_TRUE(w.object(h.book).pose.isApprox(*r.objectPose));
  EXPECT_NEAR(w.object(h.book).pose.translation().z(), 0.75 + 0.02 + 0.0005, 1e-6);
  EXPECT_FALSE(w.objectInCollision(h.book));
  EXPECT_FALSE(w.agentInCollision(h.pr2));
  // The shelf is out of reach from here; not holding anything fails at once.
  TaskResult shelf = placeTask(w, h.pr2, h.book, w.supportIndex("shelf_top"));
  EXPECT_FALSE(shelf.ok);
  EXPECT_NE(shelf.reason.find("does not hold"), std::string::npos) << shelf.reason;
}

TEST(Place, UnreachableSupportSaysSo) {
  Holding h = pr2HoldingBook();
  TaskOptions o;
  o.maxCandidates = 10;
  TaskResult r = placeTask(*h.world, h.pr2, h.book, h.world->supportIndex("shelf_top"), o);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.reason.find("no feasible placement among 10 tried"), std::string::npos) << r.reason;
  EXPECT_NE(r.reason.find("unreachable"), std::string::npos) << r.reason;
}

// A robot and a human facing each other 0.9 m apart, the robot holding a book.
Holding faceToFace() {
  nlohmann::json pr2 = test::pr2("R", 0, 0, 0);
  pr2["end_effectors"][0]["max_opening"] = 0.16;
  nlohmann::json human = test::human("H", 0.9, 0, 3.14159);
  human["end_effectors"][0]["tool"] = {{"xyz", {0.11, 0, 0}}};
  human["end_effectors"][0]["max_opening"] = 0.16;
  nlohmann::json scene = {
      {"agents", {pr2, human}},
      {"furniture", nlohmann::json::array({test::box("table", 0.6, 0.6, 0.95, 0.75, -0.9, 0.475)})},
      {"objects", nlohmann::json::array({test::box("book", 0.22, 0.15, 0.04, 0.6, -0.7, 0.97)})},
      {"supports", {{{"name", "table_top"}, {"furniture", "table"}, {"margin", 0.03}}}}};
  Holding h{test::makeWorld(scene), 0, 0, 1};
  h.book = h.world->requireObject("book");
  // In hand: at the gripper in the carry posture, then attached.
  GeometricWorld& w = *h.world;
  w.setJoints(h.pr2, w.agent(h.pr2).navigationPosture);
  Eigen::Isometry3d tool = w.effectorPose(h.pr2, 0);
  Eigen::Isometry3d objectToTool;
  for (const Grasp& g : sampleGrasps(w.object(h.book).shape, 0.16))
    if (g.label == "top") {
      objectToTool = g.objectToTool;
      break;
    }
  w.setObjectPose(h.book, tool * objectToTool.inverse());
  w.attach(h.book, h.pr2, w.agent(h.pr2).effectors[0].chain.tipLink());
  return h;
}

TEST(Give, HandOverReachableByRobotAndHuman) {
  Holding h = faceToFace();
  GeometricWorld& w = *h.world;
  ASSERT_FALSE(w.objectInCollision(h.book));
  const GeometricSnapshot before = w.snapshot();
  TaskResult r = giveTask(w, h.pr2, h.book, h.human);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_EQ(w.snapshot(), before);
  ASSERT_TRUE(r.objectPose && r.otherGrasp);
  // Both arms move: the robot's to the hand-over pose and back, the human's to take it.
  bool robot = false, human = false;
  for (const ArmPath& m : r.motions) {
    robot = robot || m.agent == h.pr2;
    human = human || m.agent == h.human;
  }
  EXPECT_TRUE(robot && human);
  // At the hand-over pose the object is between the two, in both hands' reach.
  const Eigen::Vector3d p = r.objectPose->translation();
  EXPECT_GT(p.x(), 0.3);
  EXPECT_LT(p.x(), 1.0);
  EXPECT_GT(p.z(), 0.85);
  applyChanges(w, r.changes);
  ASSERT_TRUE(w.object(h.book).heldBy.has_value());
  EXPECT_EQ(w.object(h.book).heldBy->agent, h.human);
  EXPECT_FALSE(w.agentInCollision(h.pr2));
  EXPECT_FALSE(w.agentInCollision(h.human));
  // Too far apart: refused before any IK.
  w.restore(before);
  w.setBase(h.human, {6, 0, 3.14159});
  TaskResult far = giveTask(w, h.pr2, h.book, h.human);
  EXPECT_FALSE(far.ok);
  EXPECT_NE(far.reason.find("apart"), std::string::npos) << far.reason;
}

TEST(Show, HeldUpWhereTheViewerSeesIt) {
  Holding h = faceToFace();
  GeometricWorld& w = *h.world;
  TaskResult r = showTask(w, h.pr2, h.book, h.human);
  ASSERT_TRUE(r.ok) << r.reason;
  applyChanges(w, r.changes);
  EXPECT_TRUE(canSee(w, h.human, h.book).visible);
  // A wall between them: nothing to show.
  nlohmann::json scene = {
      {"agents", {test::pr2("R", 0, 0, 0), test::human("H", 2.0, 0, 3.14159)}},
      {"furniture", nlohmann::json::array({test::wall("wall", 1.2, -2, 1.2, 2)})},
      {"objects", nlohmann::json::array({test::box("book", 0.22, 0.15, 0.04, 0, 0, 0.02)})}};
  scene["agents"][0]["end_effectors"][0]["max_opening"] = 0.16;
  auto walled = test::makeWorld(scene);
  walled->setJoints(0, walled->agent(0).navigationPosture);
  const int book = walled->requireObject("book");
  Eigen::Isometry3d tool = walled->effectorPose(0, 0);
  walled->setObjectPose(
      book, tool * sampleGrasps(walled->object(book).shape, 0.16)[0].objectToTool.inverse());
  walled->attach(book, 0, walled->agent(0).effectors[0].chain.tipLink());
  TaskOptions o;
  o.maxCandidates = 8;
  TaskResult hidden = showTask(*walled, 0, book, 1, o);
  EXPECT_FALSE(hidden.ok);
  EXPECT_NE(hidden.reason.find("not visible"), std::string::npos) << hidden.reason;
  EXPECT_NE(hidden.reason.find("wall"), std::string::npos) << hidden.reason;
}

TEST(MakeAccessible, PlacedWhereTheTargetCanGraspIt) {
  // The library example: the PR2 at the member's desk with book1 in hand.
  auto w = std::make_unique<GeometricWorld>(
      loadSceneFile(test::gtpDir() / "../examples/library/scene.json"));
  const int pr2 = w->requireAgent("PR2"), h1 = w->requireAgent("H1");
  const int book = w->requireObject("book1"), desk = w->supportIndex("desk_top");
  w->setBase(pr2, *w->locations()[size_t(w->requireLocation("table_side"))].pose);
  TaskOptions quick;
  quick.planMotions = false;
  TaskResult picked = pickTask(*w, pr2, book, quick);
  ASSERT_TRUE(picked.ok) << picked.reason;
  applyChanges(*w, picked.changes);
  w->setBase(pr2, *w->locations()[size_t(w->requireLocation("desk_side"))].pose);
  const GeometricSnapshot holding = w->snapshot();
  EXPECT_FALSE(reachTask(*w, h1, book).ok) << "in the robot's hand, out of the member's reach";
  TaskResult r = makeAccessibleTask(*w, pr2, book, h1, desk);
  ASSERT_TRUE(r.ok) << r.reason;
  ASSERT_TRUE(r.otherGrasp.has_value());
  applyChanges(*w, r.changes);
  EXPECT_FALSE(w->object(book).heldBy.has_value());
  EXPECT_FALSE(w->objectInCollision(book));
  TaskResult reach = reachTask(*w, h1, book);
  EXPECT_TRUE(reach.ok) << reach.reason;
  // Away from the desk the member reaches nothing on it.
  w->restore(holding);
  w->setBase(h1, {2.0, 1.5, 0});
  TaskOptions o;
  o.maxCandidates = 6;
  TaskResult no = makeAccessibleTask(*w, pr2, book, h1, desk, o);
  EXPECT_FALSE(no.ok);
  EXPECT_NE(no.reason.find("out of the target's reach"), std::string::npos) << no.reason;
}

TEST(Reach, FromWhereTheAgentStands) {
  auto w = library();
  const int pr2 = w->requireAgent("PR2"), book = w->requireObject("book1");
  EXPECT_FALSE(reachTask(*w, pr2, book).ok);
  w->setBase(pr2, *w->locations()[size_t(w->requireLocation("table_side"))].pose);
  TaskResult r = reachTask(*w, pr2, book);
  EXPECT_TRUE(r.ok) << r.reason;
  EXPECT_TRUE(r.grasp.has_value());
}

TEST(ArmMotion, AroundAnObstacleReproducibly) {
  auto w = library();
  const int pr2 = w->requireAgent("PR2");
  const Eigen::VectorXd start = chainJoints(*w, pr2, 0);
  const Eigen::VectorXd goal =
      w->agent(pr2).effectors[0].chain.extract(w->agent(pr2).navigationPosture);
  ArmMotionResult m = planArmMotion(*w, pr2, 0, goal);
  ASSERT_TRUE(m.ok) << m.reason;
  EXPECT_TRUE(m.path.waypoints.front().isApprox(start));
  EXPECT_TRUE(m.path.waypoints.back().isApprox(goal));
  ArmMotionResult again = planArmMotion(*w, pr2, 0, goal);
  ASSERT_EQ(again.path.waypoints.size(), m.path.waypoints.size());
  // A goal in collision is refused with the contact.
  Eigen::VectorXd bad = goal;
  bad[1] = 1.39;  // shoulder lift down
  bad[3] = 0;     // elbow straight: the hand in the base
  ArmMotionResult r = planArmMotion(*w, pr2, 0, bad);
  if (!armStateValid(*w, pr2, 0, bad)) {
    EXPECT_FALSE(r.ok);
    EXPECT_NE(r.reason.find("goal configuration in collision"), std::string::npos) << r.reason;
  }
}

}  // namespace
}  // namespace hatp::gtp
