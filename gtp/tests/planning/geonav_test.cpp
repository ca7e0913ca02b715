// The DWR-like navigation scenario (examples/geonav): an obstacle in the shared OctoMap decides
// the route, and a robot that cannot get out leaves the job to another.
#include "planning/planning_util.hpp"

namespace hatp::gtp {
namespace {

nlohmann::json sceneJson() {
  return nlohmann::json::parse(test::source("examples/geonav/scene.json"));
}

test::Geo geonav(const nlohmann::json& scene, AdapterOptions o = {}) {
  return test::load(test::source("examples/geonav/geonav.hatp"),
                    test::source("examples/geonav/problem.hatp"),
                    test::sceneJson(scene, "examples/geonav"), o);
}

TEST(GeoNav, TheBlockedCorridorSendsTheRobotTheOtherWay) {
  test::Geo g = geonav(sceneJson());
  SearchResult r = test::plan(g, "Reach(L3)", SearchMode::Optimal);
  EXPECT_EQ(test::actions(*g.model, r), "Navigate(R1, L1, WB) Navigate(R1, WB, L3)");
  EXPECT_EQ(r.status, PlanStatus::Optimal);
}

TEST(GeoNav, WithoutTheObstacleTheShorterNorthRouteWins) {
  nlohmann::json scene = sceneJson();
  scene.erase("occupancy");
  test::Geo g = geonav(scene);
  SearchResult r = test::plan(g, "Reach(L3)", SearchMode::Optimal);
  EXPECT_EQ(test::actions(*g.model, r), "Navigate(R1, L1, WA) Navigate(R1, WA, L3)");
}

TEST(GeoNav, ARobotBoxedInByTheMapLeavesTheTripToAnother) {
  nlohmann::json scene = sceneJson();
  // Sensed clutter all around R1 (and the north corridor clear, so that R2's trip is a plain
  // one whatever the machine's load: R1's enclosed queries are what this is about).
  auto& boxes = scene["occupancy"]["boxes"];
  boxes = nlohmann::json::array();
  boxes.push_back({{"min", {-0.9, -0.9, 0.0}}, {"max", {0.9, -0.7, 1.0}}});
  boxes.push_back({{"min", {-0.9, 0.7, 0.0}}, {"max", {0.9, 0.9, 1.0}}});
  boxes.push_back({{"min", {-0.9, -0.9, 0.0}}, {"max", {-0.7, 0.9, 1.0}}});
  boxes.push_back({{"min", {0.7, -0.9, 0.0}}, {"max", {0.9, 0.9, 1.0}}});
  test::Geo g = geonav(scene);
  SearchResult r = test::plan(g, "Reach(L3)", SearchMode::Optimal);
  EXPECT_EQ(test::actions(*g.model, r), "Navigate(R2, P2, WA) Navigate(R2, WA, L3)");
  // R1's attempts failed geometrically: enclosed.
  EXPECT_GT(g.adapter->stats().failures, 0u);
}

}  // namespace
}  // namespace hatp::gtp
