// SessionGeometry's occupancy updates: checked whole before anything is queued, applied only at
// commit() (after the journal write), dropped by rollback() before it, and the octree's snapshot
// pair (occupancySnapshot / restoreOccupancy) that session snapshots can carry.
#include "hatp/server/session_geometry.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "hatp/gtp/occupancy.hpp"
#include "hatp/gtp/scene.hpp"

namespace hatp::server {
namespace {

using nlohmann::json;

json geonavFloor() {
  std::ifstream in(std::string(HATP_SOURCE_DIR) + "/examples/geonav/scene.json");
  std::stringstream text;
  text << in.rdbuf();
  json scene = json::parse(text.str());
  scene.erase("$schema");
  scene["occupancy"].erase("boxes");
  return scene;
}

// A wall of points across the north corridor at x, seen from (4.0, 2.3, 1.2).
json wall(double x, double y0 = 1.0, double y1 = 3.4) {
  std::vector<float> xyz;
  for (double y = y0; y <= y1 + 1e-9; y += 0.05)
    for (double z = 0; z <= 1.5 + 1e-9; z += 0.05)
      xyz.insert(xyz.end(), {float(x), float(y), float(z)});
  return {{"type", "cloud"}, {"origin", {4.0, 2.3, 1.2}}, {"points", gtp::encodePointsBase64(xyz)}};
}

size_t occupied(SessionGeometry& g) {
  return g.occupancyJson(false)["occupied"].get<size_t>();
}

TEST(SessionOccupancy, AppliedAtCommitAndDroppedByARollbackBeforeIt) {
  SessionGeometry g(geonavFloor());
  EXPECT_EQ(occupied(g), 0u);
  const size_t before = g.mark();
  json summary = g.applyOccupancy(json::array({wall(5.6)}));
  EXPECT_EQ(summary["points"], 49 * 31);
  EXPECT_EQ(occupied(g), 0u);  // not journaled yet
  EXPECT_EQ(g.occupancyJson(false)["pending_changes"], 1);
  g.rollback(before);  // the journal write failed
  g.commit();
  EXPECT_EQ(occupied(g), 0u);
  g.applyOccupancy(json::array({wall(5.6)}));
  g.commit();
  EXPECT_GT(occupied(g), 50u);
  EXPECT_EQ(g.stateJson()["occupancy"]["points_inserted"], 49 * 31);
  // A scene change behind a held occupancy update waits for it, in order.
  g.applyOccupancy(
      json::array({json{{"type", "occupied"}, {"min", {1, -3, 0}}, {"max", {1.5, -2.5, 0.5}}}}));
  json moved = g.applyScene(
      json::array({json{{"agent", "R2"}, {"base", {{"x", -1.0}, {"y", -2.9}, {"theta", 0}}}}}));
  EXPECT_EQ(moved, json({{"deferred", 1}}));
  g.commit();
  EXPECT_NEAR(g.stateJson()["agents"]["R2"]["base"]["x"].get<double>(), -1.0, 1e-9);
}

TEST(SessionOccupancy, BadItemsNameTheirPathAndQueueNothing) {
  SessionGeometry g(geonavFloor());
  json nan = wall(5.6, 1.0, 1.2);
  std::vector<float> xyz = gtp::decodePointsBase64(nan["points"].get<std::string>());
  xyz[7] = std::nanf("");
  nan["points"] = gtp::encodePointsBase64(xyz);
  const std::vector<std::pair<json, std::string>> cases = {
      {nan, "/1/points"},
      {json{{"type", "cloud"}, {"origin", {4, 2.3, 1.2}}, {"points", ""}}, "/1/points"},
      {json{{"type", "cloud"}, {"origin", {4, 2.3, 50}}, {"points", wall(5.6)["points"]}},
       "/1/origin"},
      {json{{"type", "free"}, {"min", {1, 1, 1}}, {"max", {0, 2, 2}}}, "/1/max"},
      {json{{"type", "sphere"}}, "/1/type"},
  };
  for (const auto& [bad, path] : cases) {
    try {
      g.applyOccupancy(json::array({wall(5.6), bad}));
      ADD_FAILURE() << "accepted " << bad.dump().substr(0, 200);
    } catch (const gtp::SceneError& e) {
      EXPECT_EQ(e.path(), path) << e.what();
    }
  }
  EXPECT_NE(std::string(gtp::SceneError("/1/points", "x").what()).find("/1/points"),
            std::string::npos);
  g.commit();
  EXPECT_EQ(occupied(g), 0u);
  EXPECT_EQ(g.occupancyJson(false)["pending_changes"], 0);
}

TEST(SessionOccupancy, SnapshotRestoresTheSameOctreeAndLaterUpdatesAgree) {
  SessionGeometry a(geonavFloor()), b(geonavFloor());
  a.applyOccupancy(json::array({wall(5.6), wall(7.0, 1.0, 2.0)}));
  a.commit();
  b.restoreOccupancy(a.occupancySnapshot());
  EXPECT_EQ(a.occupancyJson(true)["keys"], b.occupancyJson(true)["keys"]);
  EXPECT_GT(a.occupancyJson(true)["keys"].size(), 100u);
  // Log-odds are kept: a ray through part of the wall, three times, frees the same voxels.
  for (int i = 0; i < 3; ++i)
    for (SessionGeometry* g : {&a, &b}) {
      json through = wall(6.5, 1.5, 2.0);
      g->applyOccupancy(json::array({through}));
      g->commit();
    }
  EXPECT_EQ(a.occupancyJson(true)["keys"], b.occupancyJson(true)["keys"]);
  EXPECT_THROW(b.restoreOccupancy("not an octree"), std::runtime_error);
}

}  // namespace
}  // namespace hatp::server
