// Robot models from URDF, forward kinematics, Jacobians, damped-least-squares IK.
#include "hatp/gtp/kinematics.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "gtp_test_util.hpp"

namespace hatp::gtp {
namespace {

using std::numbers::pi;

// Two revolute joints about z at height 0.5: links of 1.0 and 0.5 m, the tip at the end.
const char* kTwoLink = R"(<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/>
  <link name="l1"><collision><origin xyz="0.5 0 0"/><geometry><box size="1 0.1 0.1"/></geometry></collision></link>
  <link name="l2"><collision><origin xyz="0.25 0 0"/><geometry><box size="0.5 0.1 0.1"/></geometry></collision></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="1.0 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.5 0 0"/></joint>
</robot>)";

Eigen::Vector2d q2(double a, double b) {
  return Eigen::Vector2d(a, b);
}

TEST(Kinematics, TwoLinkForwardKinematicsMatchesHandComputedValues) {
  RobotModel m = RobotModel::fromUrdf(kTwoLink);
  ASSERT_EQ(m.variableCount(), 2u);
  ASSERT_EQ(m.links().size(), 4u);
  EXPECT_EQ(m.links()[0].name, "base");
  KinematicChain c = m.chain("", "tip");
  EXPECT_EQ(c.dof(), 2u);
  EXPECT_NEAR(c.maxReach(), 1.5, 1e-12);

  struct Case {
    double a, b, x, y, yaw;
  };
  const Case cases[] = {
      {0, 0, 1.5, 0, 0},
      {pi / 2, 0, 0, 1.5, pi / 2},
      {pi / 2, -pi / 2, 0.5, 1.0, 0},
      {0, pi / 2, 1.0, 0.5, pi / 2},
      {-pi / 4, pi / 4, std::sqrt(0.5) + 0.5, -std::sqrt(0.5), 0},
      {0.3, 0.7, std::cos(0.3) + 0.5 * std::cos(1.0), std::sin(0.3) + 0.5 * std::sin(1.0), 1.0},
  };
  for (const Case& k : cases) {
    SCOPED_TRACE(testing::Message() << "q = " << k.a << ", " << k.b);
    Eigen::VectorXd q = q2(k.a, k.b);
    Eigen::Isometry3d t = c.forward(q);
    EXPECT_NEAR(t.translation().x(), k.x, 1e-12);
    EXPECT_NEAR(t.translation().y(), k.y, 1e-12);
    EXPECT_NEAR(t.translation().z(), 0.5, 1e-12);
    Eigen::Matrix3d expected =
        Eigen::AngleAxisd(k.yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    EXPECT_LT((t.linear() - expected).norm(), 1e-12);
    // The whole-model pass agrees with the chain.
    std::vector<Eigen::Isometry3d> poses;
    m.linkPoses(q, poses);
    EXPECT_LT((poses[size_t(m.linkIndex("tip"))].matrix() - t.matrix()).norm(), 1e-12);
    EXPECT_LT((m.linkPose(q, m.linkIndex("l2")).translation() -
               Eigen::Vector3d(std::cos(k.a), std::sin(k.a), 0.5))
                  .norm(),
              1e-12);
  }
}

TEST(Kinematics, PrismaticJointsAndRpyOrigins) {
  const char* urdf = R"(<robot name="p">
    <link name="a"/><link name="b"/><link name="c"/>
    <joint name="slide" type="prismatic"><parent link="a"/><child link="b"/>
      <origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/><axis xyz="1 0 0"/>
      <limit lower="0" upper="0.5" effort="1" velocity="1"/></joint>
    <joint name="fix" type="fixed"><parent link="b"/><child link="c"/>
      <origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/></joint>
  </robot>)";
  RobotModel m = RobotModel::fromUrdf(urdf);
  Eigen::VectorXd q(1);
  q << 0.3;
  Eigen::Isometry3d t = m.linkPose(q, m.linkIndex("c"));
  // The slide axis is the rotated x, i.e. world y.
  EXPECT_LT((t.translation() - Eigen::Vector3d(1, 0.3, 0.2)).norm(), 1e-12);
  Eigen::Matrix3d r = rotationFromRpy(Eigen::Vector3d(0, 0, pi / 2)) *
                      rotationFromRpy(Eigen::Vector3d(pi / 2, 0, 0));
  EXPECT_LT((t.linear() - r).norm(), 1e-12);
  // Limits clamp.
  q << 2.0;
  EXPECT_DOUBLE_EQ(m.clamp(q)[0], 0.5);
  EXPECT_FALSE(m.withinLimits(q));
}

TEST(Kinematics, RefusesBadUrdfWithAClearMessage) {
  EXPECT_THROW(RobotModel::fromUrdf("<robot name='x'><link name='a'/>"), ModelError);
  try {
    RobotModel::fromUrdf(R"(<robot name="f"><link name="a"/><link name="b"/>
      <joint name="free" type="floating"><parent link="a"/><child link="b"/></joint></robot>)");
    FAIL();
  } catch (const ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("floating or planar"), std::string::npos) << e.what();
  }
  try {
    RobotModel::fromUrdf(R"(<robot name="f"><link name="a"/><link name="b"/>
      <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint></robot>)");
    FAIL();
  } catch (const ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("j"), std::string::npos) << e.what();
  }
}

TEST(Kinematics, ShippedModelsLoad) {
  RobotModel pr2 = RobotModel::fromUrdfFile(test::gtpDir() / "models/pr2_like.urdf");
  EXPECT_EQ(pr2.name(), "pr2_like");
  EXPECT_EQ(pr2.variableCount(), 10u);  // torso, head pan/tilt, 7 arm joints
  KinematicChain arm = pr2.chain("torso_lift_link", "r_gripper_tool_frame");
  EXPECT_EQ(arm.dof(), 7u);
  EXPECT_EQ(pr2.skippedMeshes(), 0u);
  // Arm straight forward at zero: the tool point is shoulder + 0.1 + 0.4 + 0.321 + 0.18.
  Eigen::Isometry3d t = arm.forward(Eigen::VectorXd::Zero(7));
  EXPECT_LT((t.translation() - Eigen::Vector3d(1.001, -0.188, 0)).norm(), 1e-9);

  RobotModel human = RobotModel::fromUrdfFile(test::gtpDir() / "models/human.urdf");
  EXPECT_EQ(human.variableCount(), 9u);  // head pan, 2 x 4 arm joints
  EXPECT_EQ(human.chain("torso", "r_hand").dof(), 4u);
  EXPECT_THROW(human.chain("r_hand", "torso"), ModelError);  // not an ancestor
  EXPECT_THROW(human.chain("torso", "nose"), ModelError);
}

TEST(Kinematics, JacobianMatchesFiniteDifferences) {
  RobotModel pr2 = RobotModel::fromUrdfFile(test::gtpDir() / "models/pr2_like.urdf");
  KinematicChain arm = pr2.chain("base_footprint", "r_gripper_tool_frame");
  ASSERT_EQ(arm.dof(), 8u);  // with the torso lift
  Rng rng(5);
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXd q(8);
    for (int i = 0; i < 8; ++i) q[i] = rng.uniform(arm.lower()[i], arm.upper()[i]);
    KinematicChain::Jacobian j;
    Eigen::Isometry3d t = arm.forward(q, &j);
    const double h = 1e-7;
    for (int i = 0; i < 8; ++i) {
      Eigen::VectorXd qh = q;
      qh[i] += h;
      Eigen::Isometry3d th = arm.forward(qh);
      Eigen::Vector3d dp = (th.translation() - t.translation()) / h;
      Eigen::Vector3d dw = rotationError(th.linear(), t.linear()) / h;
      EXPECT_LT((dp - j.col(i).head<3>()).norm(), 1e-5) << "joint " << i;
      EXPECT_LT((dw - j.col(i).tail<3>()).norm(), 1e-5) << "joint " << i;
    }
  }
}

TEST(Kinematics, IkReachesReachableTargetsOfTheTwoLinkArm) {
  RobotModel m = RobotModel::fromUrdf(kTwoLink);
  KinematicChain c = m.chain("", "tip");
  IkOptions o;
  o.orientation = false;
  Eigen::Isometry3d target = Eigen::Isometry3d::Identity();
  target.translation() = Eigen::Vector3d(1.2, 0.4, 0.5);
  IkResult r = solveIk(c, target, Eigen::VectorXd::Zero(2), o);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_LT((c.forward(r.q).translation() - target.translation()).norm(), 1e-4);
}

TEST(Kinematics, IkReportsUnreachableTargets) {
  RobotModel m = RobotModel::fromUrdf(kTwoLink);
  KinematicChain c = m.chain("", "tip");
  IkOptions o;
  o.orientation = false;
  Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
  far.translation() = Eigen::Vector3d(1.6, 0.2, 0.5);
  IkResult r = solveIk(c, far, Eigen::VectorXd::Zero(2), o);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.attempts, 0);  // refused before iterating
  EXPECT_NE(r.reason.find("out of reach"), std::string::npos) << r.reason;

  // Within the outer bound but in the hole the joint limits leave around the base (|q2| <= 3
  // keeps the tip at least 0.51 m from the axis).
  Eigen::Isometry3d hole = Eigen::Isometry3d::Identity();
  hole.translation() = Eigen::Vector3d(0.3, 0, 0.5);
  o.restarts = 10;
  r = solveIk(c, hole, Eigen::VectorXd::Zero(2), o);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.attempts, 11);
  EXPECT_GT(r.positionError, 0.15);
  EXPECT_NE(r.reason.find("no solution in 11 attempts"), std::string::npos) << r.reason;
  EXPECT_TRUE(m.withinLimits(r.q));
}

TEST(Kinematics, IkSolvesPoseTargetsOfThe7DofArmWithinLimits) {
  RobotModel pr2 = RobotModel::fromUrdfFile(test::gtpDir() / "models/pr2_like.urdf");
  KinematicChain arm = pr2.chain("torso_lift_link", "r_gripper_tool_frame");
  Rng rng(11);
  int solved = 0, total = 30;
  for (int trial = 0; trial < total; ++trial) {
    Eigen::VectorXd q(7);
    for (int i = 0; i < 7; ++i) q[i] = rng.uniform(arm.lower()[i], arm.upper()[i]);
    Eigen::Isometry3d target = arm.forward(q);
    IkOptions o;
    o.seed = uint64_t(trial) + 1;
    IkResult r = solveIk(arm, target, Eigen::VectorXd::Zero(7), o);
    if (!r.ok) {
      ADD_FAILURE() << "trial " << trial << ": " << r.reason;
      continue;
    }
    ++solved;
    Eigen::Isometry3d got = arm.forward(r.q);
    EXPECT_LT((got.translation() - target.translation()).norm(), 1e-4);
    EXPECT_LT(rotationError(target.linear(), got.linear()).norm(), 1e-3);
    for (int i = 0; i < 7; ++i) {
      if (arm.isContinuous(size_t(i))) continue;
      EXPECT_GE(r.q[i], arm.lower()[i] - 1e-12);
      EXPECT_LE(r.q[i], arm.upper()[i] + 1e-12);
    }
  }
  EXPECT_EQ(solved, total);
}

TEST(Kinematics, IkIsReproducibleAndHonoursTheAcceptanceTest) {
  RobotModel pr2 = RobotModel::fromUrdfFile(test::gtpDir() / "models/pr2_like.urdf");
  KinematicChain arm = pr2.chain("torso_lift_link", "r_gripper_tool_frame");
  Eigen::Isometry3d target = Eigen::Isometry3d::Identity();
  target.translation() = Eigen::Vector3d(0.6, -0.3, -0.2);
  target.linear() = rotationFromRpy(Eigen::Vector3d(0, 0.5, 0));
  IkOptions o;
  o.seed = 42;
  // Start far from a solution so restarts are used.
  Eigen::VectorXd start(7);
  start << -2.0, -0.5, 0.5, -2.2, 0, -2.0, 0;
  IkResult a = solveIk(arm, target, start, o);
  IkResult b = solveIk(arm, target, start, o);
  ASSERT_TRUE(a.ok) << a.reason;
  EXPECT_EQ(a.q, b.q);
  EXPECT_EQ(a.iterations, b.iterations);

  int calls = 0;
  o.accept = [&](const Eigen::VectorXd& q) {
    ++calls;
    return q[0] > 0;  // only solutions with the shoulder panned left
  };
  IkResult c = solveIk(arm, target, start, o);
  if (c.ok) {
    EXPECT_GT(c.q[0], 0);
  }
  EXPECT_EQ(c.rejected + (c.ok ? 1 : 0), calls);

  o.accept = [](const Eigen::VectorXd&) { return false; };
  o.restarts = 3;
  IkResult d = solveIk(arm, target, start, o);
  EXPECT_FALSE(d.ok);
  EXPECT_GT(d.rejected, 0);
  EXPECT_NE(d.reason.find("refused by the acceptance test"), std::string::npos) << d.reason;
}

}  // namespace
}  // namespace hatp::gtp
