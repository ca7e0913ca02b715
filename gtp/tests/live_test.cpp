// Live occupancy updates as the server calls them: point clouds with ray casting and the changed
// region, boxes and cleared regions, input validation naming the field, the compact base64
// float32 format, snapshots of the octree; and the re-check of stored solutions against them.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>

#include "gtp_test_util.hpp"
#include "hatp/gtp/manipulation.hpp"
#include "hatp/gtp/navigation.hpp"
#include "hatp/gtp/occupancy.hpp"
#include "hatp/gtp/recheck.hpp"

namespace hatp::gtp {
namespace {

using Box = Eigen::AlignedBox3d;
using V = Eigen::Vector3d;

// A wall of points at x, facing a sensor on the -x side.
std::vector<float> wallCloud(double x, double y0, double y1, double z0, double z1,
                             double step = 0.05) {
  std::vector<float> xyz;
  for (double y = y0; y <= y1 + 1e-9; y += step)
    for (double z = z0; z <= z1 + 1e-9; z += step)
      xyz.insert(xyz.end(), {float(x), float(y), float(z)});
  return xyz;
}

const Box kLimits(V(-10, -10, -1), V(10, 10, 10));

std::string fieldOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const OccupancyInputError& e) {
    return e.field();
  }
  return "<no error>";
}

TEST(LiveOccupancy, ACloudMarksItsEndsOccupiedClearsItsRaysAndSaysWhere) {
  OccupancyMap map(0.1);
  // Something known occupied in the line of sight, then seen through.
  map.setBox(Box(V(1.0, -0.2, 0.4), V(1.2, 0.2, 0.6)), true);
  ASSERT_TRUE(map.isOccupied(V(1.05, 0.05, 0.45)));
  const std::vector<float> cloud = wallCloud(3.0, -0.5, 0.5, 0.0, 1.0);
  const uint64_t before = map.version();
  OccupancyChange c = map.insertPointCloud(std::span<const float>(cloud), V(0, 0, 0.5));
  EXPECT_GT(map.version(), before);
  EXPECT_TRUE(map.isOccupied(V(3.0, 0, 0.5)));
  EXPECT_FALSE(map.isOccupied(V(2.0, 0, 0.5)));  // along a ray: free
  // One hit does not clear a voxel set with full confidence... but the box's voxels on the rays
  // had misses: some still occupied (clamped at 0.97), so they did not flip.
  EXPECT_GT(c.occupiedVoxels, 0u);
  ASSERT_FALSE(c.occupied.empty());
  // The changed region covers the wall and nothing far from it.
  const Box b = [&] {
    Box all;
    for (const auto& x : c.occupied) all.extend(x);
    return all;
  }();
  EXPECT_NEAR(b.min().x(), 3.0, 1e-5);  // the voxels [3.0, 3.1]
  EXPECT_NEAR(b.max().x(), 3.1, 1e-5);
  EXPECT_LE(b.min().y(), -0.45);
  EXPECT_GE(b.max().y(), 0.45);
  // The same cloud again changes nothing that matters (probabilities only).
  OccupancyChange again = map.insertPointCloud(std::span<const float>(cloud), V(0, 0, 0.5));
  EXPECT_EQ(again.occupiedVoxels, 0u);
  EXPECT_TRUE(again.occupied.empty());
}

TEST(LiveOccupancy, SeenThroughVoxelsAreReportedFreed) {
  OccupancyMap map(0.1);
  // A voxel hit once (not clamped): two misses make it free.
  map.updateVoxel(V(1.55, 0.05, 0.55), true);
  ASSERT_TRUE(map.isOccupied(V(1.55, 0.05, 0.55)));
  std::vector<float> behind = {3.05f, 0.05f, 0.55f};
  OccupancyChange c;
  for (int i = 0; i < 3; ++i)
    c.merge(map.insertPointCloud(std::span<const float>(behind), V(0.05, 0.05, 0.55)));
  EXPECT_FALSE(map.isOccupied(V(1.55, 0.05, 0.55)));
  EXPECT_EQ(c.freedVoxels, 1u);
  ASSERT_EQ(c.freed.size(), 1u);
  EXPECT_TRUE(c.freed[0].contains(V(1.55, 0.05, 0.55)));
}

TEST(LiveOccupancy, BoxesAndClearedRegionsReturnWhatChanged) {
  OccupancyMap map(0.1);
  OccupancyChange set = map.setBox(Box(V(0, 0, 0), V(0.5, 0.5, 0.5)), true);
  EXPECT_EQ(set.occupiedVoxels, 125u);  // centres at 0.05 ... 0.45
  EXPECT_TRUE(set.bounds().min().isZero(1e-6));
  EXPECT_TRUE(set.bounds().max().isApprox(V(0.5, 0.5, 0.5), 1e-6));
  // Setting it again: nothing flips.
  EXPECT_TRUE(map.setBox(Box(V(0, 0, 0), V(0.5, 0.5, 0.5)), true).empty());
  // Free a slab: 25 voxels stop being occupied.
  OccupancyChange freed = map.setBox(Box(V(0, 0, 0.4), V(0.5, 0.5, 0.5)), false);
  EXPECT_EQ(freed.freedVoxels, 25u);
  EXPECT_EQ(freed.occupiedVoxels, 0u);
  EXPECT_FALSE(map.isOccupied(V(0.25, 0.25, 0.45)));
  // Clearing a region forgets it (as unknown), reporting the occupied ones it removed; one hit
  // makes a forgotten voxel occupied again.
  OccupancyChange cleared = map.clearBox(Box(V(0, 0, 0), V(0.2, 0.5, 0.5)));
  EXPECT_EQ(cleared.freedVoxels, 40u);  // 2 x 5 x 4 occupied left there
  EXPECT_EQ(map.occupiedKeys().size(), 125u - 25u - 40u);
  EXPECT_FALSE(map.isOccupied(V(0.05, 0.05, 0.05)));
  map.updateVoxel(V(0.05, 0.05, 0.05), true);
  EXPECT_TRUE(map.isOccupied(V(0.05, 0.05, 0.05)));
}

TEST(LiveOccupancy, InvalidInputIsRejectedNamingTheFieldAndNothingIsApplied) {
  OccupancyMap map(0.1);
  const std::vector<float> good = wallCloud(3, 0, 0.2, 0, 0.2);
  EXPECT_NO_THROW(OccupancyMap::validatePointCloud(good, V(0, 0, 0.5), kLimits, "cloud"));
  std::vector<float> nan = good;
  nan[3 * 2 + 1] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(fieldOf([&] { OccupancyMap::validatePointCloud(nan, V(0, 0, 0.5), kLimits, "cloud"); }),
            "cloud[2].y");
  std::vector<float> inf = good;
  inf[5] = std::numeric_limits<float>::infinity();
  EXPECT_EQ(fieldOf([&] { OccupancyMap::validatePointCloud(inf, V(0, 0, 0.5), kLimits, "c"); }),
            "c[1].z");
  std::vector<float> far = good;
  far[0] = 1e6f;
  EXPECT_EQ(fieldOf([&] { OccupancyMap::validatePointCloud(far, V(0, 0, 0.5), kLimits, "c"); }),
            "c[0].x");
  EXPECT_EQ(fieldOf([&] { OccupancyMap::validatePointCloud({}, V(0, 0, 0.5), kLimits, "c"); }),
            "c");
  std::vector<float> ragged(good.begin(), good.end() - 1);
  EXPECT_EQ(fieldOf([&] { OccupancyMap::validatePointCloud(ragged, V(0, 0, 0.5), kLimits, "c"); }),
            "c");
  EXPECT_EQ(fieldOf([&] {
              OccupancyMap::validatePointCloud(good, V(0, std::nan(""), 0.5), kLimits, "c");
            }),
            "c.origin");
  EXPECT_EQ(fieldOf([&] { OccupancyMap::validatePointCloud(good, V(50, 0, 0.5), kLimits, "c"); }),
            "c.origin");
  EXPECT_EQ(fieldOf([&] {
              OccupancyMap::validateBox(Box(V(0, 0, 0), V(1, -1, 1)), kLimits, "boxes[0]");
            }),
            "boxes[0].max");
  EXPECT_EQ(fieldOf([&] {
              OccupancyMap::validateBox(Box(V(-50, 0, 0), V(1, 1, 1)), kLimits, "boxes[0]");
            }),
            "boxes[0].min");
  EXPECT_EQ(map.occupiedKeys().size(), 0u);
  // The error message says why.
  try {
    OccupancyMap::validatePointCloud(nan, V(0, 0, 0.5), kLimits, "cloud");
  } catch (const OccupancyInputError& e) {
    EXPECT_STREQ(e.what(), "cloud[2].y: not a finite number");
  }
}

TEST(LiveOccupancy, Base64Float32PointsDecodeAndBadTextIsRejected) {
  const std::vector<float> xyz = {1.5f, -2.25f, 0.125f, 3.0f, 4.0f, 1e-3f};
  const std::string text = encodePointsBase64(xyz);
  EXPECT_EQ(text.size(), 32u);  // 24 bytes
  EXPECT_EQ(decodePointsBase64(text, "points"), xyz);
  // Little-endian float32 1.0f, 0, 0 is 00 00 80 3F, 0..., as a client in any language writes it.
  const std::string one = "AACAPwAAAAAAAAAA";
  EXPECT_EQ(decodePointsBase64(one), (std::vector<float>{1.0f, 0.0f, 0.0f}));
  EXPECT_EQ(fieldOf([] { decodePointsBase64("", "u.points"); }), "u.points");
  EXPECT_EQ(fieldOf([] { decodePointsBase64("AACAPwAAAAA=", "u.points"); }), "u.points");  // 8 B
  EXPECT_EQ(fieldOf([] { decodePointsBase64("AAC*PwAAAAAAAAAA", "p"); }), "p");
  EXPECT_EQ(fieldOf([] { decodePointsBase64("AACAPwAAAAAAAAA", "p"); }), "p");  // not 4k chars
  try {
    decodePointsBase64("AACAPwAAAAA=", "p");
  } catch (const OccupancyInputError& e) {
    EXPECT_NE(std::string(e.what()).find("8 bytes: expected 12 per point"), std::string::npos);
  }
}

TEST(LiveOccupancy, SnapshotsRoundTripToTheSameOccupiedSetAndTheSameFuture) {
  OccupancyMap map(0.1);
  map.setBox(Box(V(1, 1, 0), V(1.6, 1.3, 0.8)), true);
  std::vector<float> a = wallCloud(3.0, -1, 1, 0, 1), b = wallCloud(2.5, -0.5, 0.3, 0.2, 0.9);
  map.insertPointCloud(std::span<const float>(a), V(0, 0, 0.5));
  for (auto format : {OccupancyMap::Format::Full, OccupancyMap::Format::Binary}) {
    const std::string bytes = map.serialize(format);
    auto copy = OccupancyMap::deserialize(bytes);
    EXPECT_EQ(copy->occupiedKeys(), map.occupiedKeys());
    EXPECT_DOUBLE_EQ(copy->resolution(), 0.1);
  }
  // The full stream keeps the log-odds: the same later clouds give the same map.
  auto restored = OccupancyMap::deserialize(map.serialize());
  for (auto* m : {&map, restored.get()}) {
    m->insertPointCloud(std::span<const float>(b), V(0, 0.2, 0.5));
    m->insertPointCloud(std::span<const float>(b), V(0, -0.2, 0.6));
  }
  EXPECT_EQ(restored->occupiedKeys(), map.occupiedKeys());
  // assign() replaces the contents in place (the collision world keeps its pointer).
  OccupancyMap target(0.05);
  const uint64_t v = target.version();
  target.assign(map.serialize(OccupancyMap::Format::Binary));
  EXPECT_GT(target.version(), v);
  EXPECT_EQ(target.occupiedKeys(), map.occupiedKeys());
  EXPECT_THROW(OccupancyMap::deserialize("not a map"), std::runtime_error);
  EXPECT_THROW(OccupancyMap::deserialize("# Octomap OcTree file\nid OcTree\nsize 3\n"),
               std::runtime_error);
}

TEST(LiveOccupancy, RecordedMapsAreAddedFromOctomapFilesAndPointCloudText) {
  const auto dir = std::filesystem::temp_directory_path() / "hatp_gtp_live_files";
  std::filesystem::create_directories(dir);
  OccupancyMap recorded(0.1);
  recorded.setBox(Box(V(1, 1, 0), V(1.4, 1.2, 0.3)), true);
  recorded.save(dir / "map.bt");
  {
    std::ofstream f(dir / "cloud.xyz");
    f << "# two points without an origin, then a scan\n2.05 2.05 0.05\n2.15 2.05 0.05  # end\n"
      << "origin 0 0 0.5\n3.05 0.05 0.55\n";
  }
  {
    std::ofstream f(dir / "bad.xyz");
    f << "1 2 3\n\n  4 5\n";
  }
  OccupancyMap map(0.1);
  OccupancyChange fromBt = map.addFile(dir / "map.bt", kLimits);
  EXPECT_EQ(fromBt.occupiedVoxels, recorded.occupiedKeys().size());
  EXPECT_EQ(map.occupiedKeys(), recorded.occupiedKeys());
  OccupancyChange fromText = map.addFile(dir / "cloud.xyz", kLimits);
  EXPECT_EQ(fromText.occupiedVoxels, 3u);
  EXPECT_TRUE(map.isOccupied(V(2.15, 2.05, 0.05)));
  EXPECT_TRUE(map.isOccupied(V(3.05, 0.05, 0.55)));
  EXPECT_EQ(fieldOf([&] { map.addFile(dir / "bad.xyz", kLimits); }),
            (dir / "bad.xyz").string() + ":3:6");
  EXPECT_THROW(map.addFile(dir / "missing.xyz", kLimits), std::runtime_error);
  std::filesystem::remove_all(dir);
}

// ------------------------------------------------------------------ re-checking stored solutions

// A corridor floor: walls make one corridor north of a block, the robot goes from west to east.
nlohmann::json corridorScene() {
  return {{"name", "corridor"},
          {"bounds", {{"min", {-1.5, -1.5}}, {"max", {6.5, 1.5}}}},
          {"agents", nlohmann::json::array({test::pr2("R", 0, 0)})},
          {"furniture", nlohmann::json::array({test::wall("south", -1.5, -1.2, 6.5, -1.2),
                                               test::wall("north", -1.5, 1.2, 6.5, 1.2)})},
          {"occupancy", {{"resolution", 0.1}}}};
}

StoredPlan storedNavigation(GeometricWorld& w, const Pose2& goal) {
  const int r = w.requireAgent("R");
  NavigateResult n = navigate(w, r, goal);
  EXPECT_TRUE(n.ok) << n.reason;
  StoredSolution s;
  s.label = "canNavigate(R, west, east)";
  s.task.task = "navigate";
  s.task.ok = n.ok;
  s.task.basePath = n.path;
  WorldChange base;
  base.kind = WorldChange::Kind::Base;
  base.agent = r;
  base.base = n.path.back();
  s.task.changes = {base};
  s.agents = {r};
  StoredPlan plan;
  plan.steps.push_back(s);
  prepareStoredPlan(w, plan);
  return plan;
}

TEST(Recheck, ACloudClosingTheCorridorBreaksTheBasePathNamingTheVoxelsAndClearingItMends) {
  auto w = test::makeWorld(corridorScene());
  StoredPlan plan = storedNavigation(*w, {5, 0, 0});
  ASSERT_FALSE(plan.steps[0].volume.boxes.empty());
  // A cloud far off the path (behind the north wall) changes nothing the path needs.
  OccupancyMap& map = w->occupancy();
  std::vector<float> away = wallCloud(3.0, 1.3, 1.5, 0.0, 1.0);
  OccupancyChange c0 = map.insertPointCloud(std::span<const float>(away), V(2, 1.4, 0.5));
  RecheckReport r0 = recheckPlan(*w, plan, ChangedRegion::fromOccupancy(c0));
  EXPECT_TRUE(r0.ok());
  EXPECT_TRUE(r0.checked.empty());
  EXPECT_EQ(r0.skipped, 1u);
  // A sensor at (1, 0) sees a wall across the corridor at x = 3.
  std::vector<float> wall = wallCloud(3.0, -1.15, 1.15, 0.0, 1.6);
  OccupancyMap::validatePointCloud(wall, V(1, 0, 1), w->occupancyLimits());
  OccupancyChange c = map.insertPointCloud(std::span<const float>(wall), V(1, 0, 1));
  ASSERT_GT(c.occupiedVoxels, 0u);
  RecheckReport r = recheckPlan(*w, plan, ChangedRegion::fromOccupancy(c));
  ASSERT_EQ(r.checked.size(), 1u);
  ASSERT_EQ(r.broken.size(), 1u) << r.toJson(plan).dump();
  const StepVerdict& v = r.broken[0];
  EXPECT_EQ(v.part, "base path");
  ASSERT_FALSE(v.obstacles.empty());
  EXPECT_EQ(v.obstacles[0].kind, BodyKind::Occupancy);
  EXPECT_EQ(v.obstacles[0].body, "occupancy map");
  ASSERT_FALSE(v.obstacles[0].voxels.empty());
  for (const auto& voxel : v.obstacles[0].voxels) {
    EXPECT_NEAR(voxel.center.x(), 3.05, 0.051);  // the wall's voxels
    EXPECT_TRUE(map.isOccupied(voxel.center));
  }
  EXPECT_NE(v.reason.find("canNavigate(R, west, east): base path at ("), std::string::npos)
      << v.reason;
  EXPECT_NE(v.reason.find("occupancy map ("), std::string::npos) << v.reason;
  // The world is as it was.
  EXPECT_EQ(w->agent(0).base, Pose2({0, 0, 0}));
  // Clearing the region mends it.
  OccupancyChange cleared = map.clearBox(Box(V(2.8, -1.2, -0.1), V(3.3, 1.2, 2)));
  EXPECT_GT(cleared.freedVoxels, 0u);
  RecheckReport again =
      recheckPlan(*w, plan, ChangedRegion::fromOccupancy(cleared), RecheckOptions{.all = true});
  EXPECT_TRUE(again.ok()) << again.toJson(plan).dump();
  EXPECT_EQ(again.checked.size(), 1u);
}

TEST(Recheck, AMovedAgentOrFurnitureInTheWayBreaksThePath) {
  auto w = test::makeWorld(corridorScene());
  StoredPlan plan = storedNavigation(*w, {5, 0, 0});
  // A crate (furniture) pushed into the corridor.
  nlohmann::json scene = corridorScene();
  scene["furniture"].push_back(test::box("crate", 0.6, 2.3, 1.0, 8.0, 0, 0.5));
  auto w2 = test::makeWorld(scene);
  StoredPlan plan2 = storedNavigation(*w2, {5, 0, 0});
  const int crate = w2->requireObject("crate");
  const GeometricSnapshot before = w2->snapshot();
  Eigen::Isometry3d into = Eigen::Isometry3d::Identity();
  into.translation() = V(2.5, 0, 0.5);
  w2->setObjectPose(crate, into);
  ChangedRegion change = changedSince(*w2, before);
  EXPECT_EQ(change.objects, std::vector<int>{crate});
  RecheckReport r = recheckPlan(*w2, plan2, change);
  ASSERT_EQ(r.broken.size(), 1u);
  ASSERT_FALSE(r.broken[0].obstacles.empty());
  EXPECT_EQ(r.broken[0].obstacles[0].body, "crate");
  // The robot itself is not where its path starts any more: the anchor says so.
  const GeometricSnapshot b2 = w->snapshot();
  w->setBase(0, {0.5, 0.3, 0});
  RecheckReport moved = recheckPlan(*w, plan, changedSince(*w, b2));
  ASSERT_EQ(moved.broken.size(), 1u);
  EXPECT_EQ(moved.broken[0].part, "anchor");
  EXPECT_NE(moved.broken[0].reason.find("'R' is not where the solution starts"), std::string::npos);
}

}  // namespace
}  // namespace hatp::gtp
