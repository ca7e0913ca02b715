// Geometric snapshots: restore is exact, and the collision world follows.
#include <gtest/gtest.h>

#include "gtp_test_util.hpp"
#include "hatp/gtp/world.hpp"

namespace hatp::gtp {
namespace {

std::unique_ptr<GeometricWorld> library() {
  return std::make_unique<GeometricWorld>(loadSceneFile(test::gtpDir() / "scenes/library.json"));
}

std::vector<Eigen::Isometry3d> bodyPoses(const GeometricWorld& w) {
  std::vector<Eigen::Isometry3d> out;
  for (size_t i = 0; i < w.collision().bodyCount(); ++i) out.push_back(w.collision().pose(int(i)));
  return out;
}

void expectSameBodies(const std::vector<Eigen::Isometry3d>& a,
                      const std::vector<Eigen::Isometry3d>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].matrix(), b[i].matrix()) << "body " << i;
}

// Moves everything a plan could move.
void scramble(GeometricWorld& w) {
  const int pr2 = w.requireAgent("PR2"), h1 = w.requireAgent("H1");
  w.setBase(pr2, Pose2{2.5, -0.75, -1.5708});
  Eigen::VectorXd q = w.agent(pr2).joints;
  for (Eigen::Index i = 0; i < q.size(); ++i) q[i] += 0.1 * double(i % 3) - 0.05;
  w.setJoints(pr2, q);
  w.setBase(h1, Pose2{5.0, 1.0, 1.0 / 3.0});
  Eigen::Isometry3d p = w.object(w.requireObject("book1")).pose;
  p.translation() += Eigen::Vector3d(0.1, 0.2, 0.0);
  p.rotate(Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()));
  w.setObjectPose(w.requireObject("book1"), p);
  const int hand = w.agent(h1).model->linkIndex("r_hand");
  w.attach(w.requireObject("book2"), h1, hand);
  w.setJoint(h1, "r_shoulder_pitch_joint", 0.2);
}

TEST(Snapshot, RestoreIsExact) {
  auto w = library();
  const GeometricSnapshot s0 = w->snapshot();
  const auto bodies0 = bodyPoses(*w);
  scramble(*w);
  const GeometricSnapshot s1 = w->snapshot();
  const auto bodies1 = bodyPoses(*w);
  EXPECT_FALSE(s0 == s1);
  EXPECT_NE(s0.hash(), s1.hash());

  w->restore(s0);
  EXPECT_EQ(w->snapshot(), s0);
  EXPECT_EQ(w->snapshot().hash(), s0.hash());
  expectSameBodies(bodyPoses(*w), bodies0);
  EXPECT_FALSE(w->object(w->requireObject("book2")).heldBy.has_value());

  w->restore(s1);
  EXPECT_EQ(w->snapshot(), s1);
  expectSameBodies(bodyPoses(*w), bodies1);
  // The restored grasp is live: the book follows the hand again.
  const int book2 = w->requireObject("book2");
  ASSERT_TRUE(w->object(book2).heldBy.has_value());
  Eigen::Vector3d before = w->object(book2).pose.translation();
  w->setJoint(w->requireAgent("H1"), "r_shoulder_pitch_joint", 1.0);
  EXPECT_GT((w->object(book2).pose.translation() - before).norm(), 0.1);
  EXPECT_FALSE(w->objectInCollision(book2, nullptr, [] {
    CollisionQuery q;
    q.furniture = false;
    q.objects = false;
    q.occupancy = false;
    return q;
  }()));
}

TEST(Snapshot, TrailUndoesInOrder) {
  auto w = library();
  SnapshotTrail trail;
  const GeometricSnapshot s0 = w->snapshot();
  uint64_t t0 = trail.push(*w);
  w->setBase(0, Pose2{1, 1, 1});
  const GeometricSnapshot s1 = w->snapshot();
  uint64_t t1 = trail.push(*w);
  scramble(*w);
  EXPECT_EQ(trail.size(), 2u);
  trail.undo(*w, t1);
  EXPECT_EQ(w->snapshot(), s1);
  EXPECT_EQ(trail.size(), 1u);
  trail.undo(*w, t0);
  EXPECT_EQ(w->snapshot(), s0);
  EXPECT_EQ(trail.size(), 0u);
  EXPECT_THROW(trail.undo(*w, 5), std::out_of_range);
}

TEST(Snapshot, RefusesSnapshotsOfAnotherWorld) {
  auto w = library();
  nlohmann::json scene = {{"agents", nlohmann::json::array({test::pr2("PR2", 0, 0)})}};
  auto other = test::makeWorld(scene);
  EXPECT_THROW(w->restore(other->snapshot()), std::invalid_argument);
}

TEST(Snapshot, HashIgnoresNothingButTheSignOfZero) {
  auto w = library();
  GeometricSnapshot a = w->snapshot(), b = a;
  b.bases[0].theta = -0.0;
  a.bases[0].theta = 0.0;
  EXPECT_EQ(a.hash(), b.hash());
  b.bases[0].x = std::nextafter(b.bases[0].x, 1.0);
  EXPECT_NE(a.hash(), b.hash());
  EXPECT_FALSE(a == b);
}

}  // namespace
}  // namespace hatp::gtp
