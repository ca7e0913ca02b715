// Plans whose stored geometric solutions are re-checked after live updates: a point cloud
// closing the corridor ahead breaks the stored base path (naming the voxels) and the replanned
// route avoids it; something sensed where the book was to be handed over breaks the give and a
// new search chooses another hand-over.
#include "hatp/gtp/recheck.hpp"

#include "planning/planning_util.hpp"

namespace hatp::gtp {
namespace {

using V = Eigen::Vector3d;

std::vector<float> wallCloud(double x, double y0, double y1, double z0, double z1) {
  std::vector<float> xyz;
  for (double y = y0; y <= y1 + 1e-9; y += 0.05)
    for (double z = z0; z <= z1 + 1e-9; z += 0.05)
      xyz.insert(xyz.end(), {float(x), float(y), float(z)});
  return xyz;
}

test::Geo geonavWithoutObstacle() {
  nlohmann::json scene = nlohmann::json::parse(test::source("examples/geonav/scene.json"));
  scene["occupancy"].erase("boxes");
  return test::load(test::source("examples/geonav/geonav.hatp"),
                    test::source("examples/geonav/problem.hatp"),
                    test::sceneJson(scene, "examples/geonav"));
}

TEST(RecheckPlan, ACloudClosingTheNorthCorridorBreaksTheRouteAndTheReplanGoesSouth) {
  test::Geo g = geonavWithoutObstacle();
  SearchResult r = test::plan(g, "Reach(L3)", SearchMode::Optimal);
  ASSERT_EQ(test::actions(*g.model, r), "Navigate(R1, L1, WA) Navigate(R1, WA, L3)");
  StoredPlan stored = g.adapter->storedPlan(*r.plan);
  ASSERT_EQ(stored.steps.size(), 2u);
  EXPECT_EQ(stored.steps[0].label, "canNavigate(R1, L1, WA)");
  EXPECT_EQ(stored.steps[1].action, 1u);
  EXPECT_FALSE(stored.steps[1].task.basePath.empty());
  // Nothing changed: every step holds.
  EXPECT_TRUE(recheckPlan(*g.world, stored, {}, RecheckOptions{.all = true}).ok());

  // R1 has driven to WA (executed); its sensor sees a wall across the corridor at x = 5.6.
  g.world->setBase(0, stored.steps[0].task.basePath.back());
  const std::vector<float> cloud = wallCloud(5.6, 1.0, 3.4, 0.0, 1.5);
  OccupancyMap::validatePointCloud(cloud, V(4.0, 2.3, 1.2), g.world->occupancyLimits(), "points");
  OccupancyChange c =
      g.world->occupancy().insertPointCloud(std::span<const float>(cloud), V(4.0, 2.3, 1.2));
  ASSERT_GT(c.occupiedVoxels, 20u);
  RecheckReport report =
      recheckPlan(*g.world, stored, ChangedRegion::fromOccupancy(c), RecheckOptions{.from = 1});
  ASSERT_EQ(report.broken.size(), 1u) << report.toJson(stored).dump();
  const StepVerdict& v = report.broken[0];
  EXPECT_EQ(v.action, 1u);
  EXPECT_EQ(v.part, "base path");
  ASSERT_FALSE(v.obstacles.empty());
  EXPECT_EQ(v.obstacles[0].body, "occupancy map");
  ASSERT_FALSE(v.obstacles[0].voxels.empty());
  for (const auto& voxel : v.obstacles[0].voxels) EXPECT_NEAR(voxel.center.x(), 5.6, 0.051);
  EXPECT_NE(v.reason.find("canNavigate(R1, WA, L3): base path at"), std::string::npos) << v.reason;

  // The symbolic replay (gate closed) answers from the stored solutions: the broken step false.
  g.adapter->setGate([] { return false; });
  g.adapter->setStoredAnswers(stored, &report);
  State replay(*g.model);
  auto ask = [&](Predicate p, const char* r, const char* from, const char* to) {
    const Value args[3] = {Value(g.model->findEntity(r)), Value(g.model->findEntity(from)),
                           Value(g.model->findEntity(to))};
    return g.adapter
        ->evaluate(p, FunctionCall{*g.model, replay, std::span<const Value>(args, 3), 0})
        .number;
  };
  EXPECT_EQ(ask(Predicate::Navigate, "R1", "WA", "L3"), 0);
  EXPECT_EQ(ask(Predicate::Navigate, "R1", "L1", "WA"), 1);
  EXPECT_EQ(ask(Predicate::Navigate, "R1", "L1", "WB"), 1);  // not stored: symbolic
  double length = 0;
  const auto& path = stored.steps[0].task.basePath;
  for (size_t i = 1; i < path.size(); ++i)
    length += std::hypot(path[i].x - path[i - 1].x, path[i].y - path[i - 1].y);
  EXPECT_NEAR(ask(Predicate::PathLength, "R1", "L1", "WA"), length, 1e-9);
  g.adapter->clearStoredAnswers();
  EXPECT_EQ(ask(Predicate::Navigate, "R1", "WA", "L3"), 1);
  g.adapter->setGate({});

  // Replanning from where R1 is (WA): not through the wall.
  ModelInput in;
  in.domainText = test::source("examples/geonav/geonav.hatp");
  in.states.push_back({"problem.hatp", test::source("examples/geonav/problem.hatp")});
  in.states.push_back({"now.hatp", "R1.at = WA;"});
  FunctionRegistry registry;
  g.adapter->registerFunctions(registry);
  g.model = compileModel(in, registry);
  SearchResult again = test::plan(g, "Reach(L3)", SearchMode::Optimal);
  ASSERT_TRUE(again.plan) << again.error;
  StoredPlan replanned = g.adapter->storedPlan(*again.plan);
  RecheckReport fresh = recheckPlan(*g.world, replanned, {}, RecheckOptions{.all = true});
  EXPECT_TRUE(fresh.ok()) << fresh.toJson(replanned).dump();
  // Its paths stay clear of the new voxels: round the warehouse, south of it.
  bool south = false;
  for (const auto& s : replanned.steps)
    for (const auto& p : s.task.basePath) {
      EXPECT_FALSE(p.x > 5.2 && p.x < 6.0 && p.y > 0.9) << p.x << " " << p.y;
      south = south || p.y < -2.0;
    }
  EXPECT_TRUE(south) << test::actions(*g.model, again);
}

TEST(RecheckPlan, SomethingWhereTheBookIsHandedOverBreaksTheGiveAndAnotherIsChosen) {
  test::Geo g = test::load(test::source("examples/library/library.hatp"),
                           test::source("examples/library/problem.hatp"),
                           test::sceneFile("examples/library/scene.json"));
  SearchResult r = test::plan(g, "BringBook(book1, H1)");
  ASSERT_EQ(test::actions(*g.model, r),
            "Navigate(PR2, entrance, table_side) Pick(PR2, book1, table1) "
            "Navigate(PR2, table_side, member_side) Give(PR2, book1, H1)");
  StoredPlan stored = g.adapter->storedPlan(*r.plan);
  ASSERT_EQ(stored.steps.size(), 4u);
  const StoredSolution& give = stored.steps[3];
  ASSERT_EQ(give.task.task, "give");
  ASSERT_TRUE(give.task.objectPose);
  EXPECT_FALSE(give.volume.boxes.empty());
  // The robot did the first three actions.
  for (size_t k = 0; k < 3; ++k) applyChanges(*g.world, stored.steps[k].task.changes);
  // A sensor reports a box-sized obstacle where the hand-over was to be.
  const V at = give.task.objectPose->translation();
  OccupancyChange c = g.world->occupancy().setBox(
      Eigen::AlignedBox3d(at - V(0.08, 0.08, 0.08), at + V(0.08, 0.08, 0.08)), true);
  ASSERT_GT(c.occupiedVoxels, 0u);
  RecheckReport report =
      recheckPlan(*g.world, stored, ChangedRegion::fromOccupancy(c), RecheckOptions{.from = 3});
  ASSERT_EQ(report.checked, std::vector<size_t>{3});
  ASSERT_EQ(report.broken.size(), 1u) << report.toJson(stored).dump();
  EXPECT_EQ(report.broken[0].obstacles.at(0).body, "occupancy map");
  EXPECT_NE(report.broken[0].reason.find("canGive(PR2, book1, H1): "), std::string::npos);
  EXPECT_FALSE(report.broken[0].obstacles[0].voxels.empty());
  // The same by the executed set (a team plan is executed in partial order): steps of
  // executed actions are skipped and their changes not replayed, whatever `from` says.
  RecheckReport byDone = recheckPlan(*g.world, stored, ChangedRegion::fromOccupancy(c),
                                     RecheckOptions{.executed = {true, true, true}});
  EXPECT_EQ(byDone.checked, std::vector<size_t>{3});
  ASSERT_EQ(byDone.broken.size(), 1u);
  EXPECT_EQ(byDone.broken[0].reason, report.broken[0].reason);

  // Planning again from there chooses another hand-over, clear of the obstacle.
  ModelInput in;
  in.domainText = test::source("examples/library/library.hatp");
  in.states.push_back({"problem.hatp", test::source("examples/library/problem.hatp")});
  in.states.push_back({"now.hatp",
                       "PR2.at = member_side; PR2.holds = book1; book1.heldBy = PR2; "
                       "book1.on = NULL;"});
  FunctionRegistry registry;
  g.adapter->registerFunctions(registry);
  g.model = compileModel(in, registry);
  SearchResult again = test::plan(g, "BringBook(book1, H1)");
  ASSERT_EQ(test::actions(*g.model, again), "Give(PR2, book1, H1)")
      << again.error << " / " << g.adapter->lastFailure();
  StoredPlan replanned = g.adapter->storedPlan(*again.plan);
  ASSERT_EQ(replanned.steps.size(), 1u);
  EXPECT_GT((replanned.steps[0].task.objectPose->translation() - at).norm(), 0.1);
  EXPECT_TRUE(recheckPlan(*g.world, replanned, {}, RecheckOptions{.all = true}).ok());
}

}  // namespace
}  // namespace hatp::gtp

namespace hatp::gtp {
namespace {

// The cache keys a query by what it depends on: the librarian moving by the shelf does not
// invalidate the robot's pick at the table; the librarian stepping up to the table does, and
// so does a sensor update.
TEST(CacheByDependency, AnotherAgentMovingFarAwayKeepsTheAnswerOneMovingCloseDoesNot) {
  test::Geo g = test::load(test::source("examples/library/library.hatp"),
                           test::source("examples/library/problem.hatp"),
                           test::sceneFile("examples/library/scene.json"));
  GeometricWorld& w = *g.world;
  const int pr2 = w.requireAgent("PR2"), h2 = w.requireAgent("H2");
  w.setBase(pr2, *w.locations()[size_t(w.requireLocation("table_side"))].pose);
  State state(*g.model);
  g.adapter->bind(*g.model);
  const Value args[2] = {Value(g.model->findEntity("PR2")), Value(g.model->findEntity("book1"))};
  FunctionCall call{*g.model, state, std::span<const Value>(args, 2), 0};
  auto pick = [&] { return g.adapter->evaluate(Predicate::Pick, call).number; };
  ASSERT_EQ(pick(), 1);
  const uint64_t computed = g.adapter->stats().computed;
  // H2 walks along the shelf, 3 m from the table.
  w.setBase(h2, {5.6, -1.5, 0});
  EXPECT_EQ(pick(), 1);
  EXPECT_EQ(g.adapter->stats().computed, computed) << "answered from the cache";
  // H2 comes to the table, next to the robot's arm: recomputed.
  w.setBase(h2, {2.0, -0.9, 0});
  pick();
  EXPECT_GT(g.adapter->stats().computed, computed);
  const uint64_t after = g.adapter->stats().computed;
  // A sensor update is a new map: recomputed too.
  w.setBase(h2, {5.6, -1.5, 0});
  pick();  // (the key of the first answer again)
  EXPECT_EQ(g.adapter->stats().computed, after);
  w.occupancy().setBox(Eigen::AlignedBox3d(V(-1, 2, 0), V(-0.8, 2.2, 0.2)), true);
  pick();
  EXPECT_GT(g.adapter->stats().computed, after);
}

}  // namespace
}  // namespace hatp::gtp
