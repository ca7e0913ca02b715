// The paper's library scenario (examples/library) planned through the real search.
#include "planning/planning_util.hpp"

namespace hatp::gtp {
namespace {

test::Geo library(AdapterOptions o = {}) {
  return test::load(test::source("examples/library/library.hatp"),
                    test::source("examples/library/problem.hatp"),
                    test::sceneFile("examples/library/scene.json"), o);
}

TEST(Library, HandsTheBookToTheMember) {
  test::Geo g = library();
  const GeometricSnapshot before = g.world->snapshot();
  SearchResult r = test::plan(g, "BringBook(book1, H1)");
  EXPECT_EQ(test::actions(*g.model, r),
            "Navigate(PR2, entrance, table_side) Pick(PR2, book1, table1) "
            "Navigate(PR2, table_side, member_side) Give(PR2, book1, H1)");
  EXPECT_EQ(g.world->snapshot(), before) << "backtracking restores the world";
}

TEST(Library, BusyMemberGetsTheBookOnTheirDesk) {
  test::Geo g = library();
  ModelInput in;
  in.domainText = test::source("examples/library/library.hatp");
  in.states.push_back({"problem.hatp", test::source("examples/library/problem.hatp")});
  in.states.push_back({"busy.hatp", "H1.busy = true;"});
  FunctionRegistry registry;
  g.adapter->registerFunctions(registry);
  g.model = compileModel(in, registry);
  SearchResult r = test::plan(g, "BringBook(book1, H1)");
  EXPECT_EQ(test::actions(*g.model, r),
            "Navigate(PR2, entrance, table_side) Pick(PR2, book1, table1) "
            "Navigate(PR2, table_side, desk_side) MakeAccessible(PR2, book1, desk, H1)");
  ASSERT_TRUE(r.plan);
  // The placement is on the desk, and the member can take it from there.
  auto placed = nlohmann::json::parse(r.plan->actions.back().attachments.at(0)->toJson());
  EXPECT_EQ(placed["predicate"], "canMakeAccessible");
  // On the desk top (1 m), resting on one of its faces.
  const double z = placed["object_pose"]["xyz"][2].get<double>();
  EXPECT_TRUE(std::abs(z - 1.0205) < 1e-4 || std::abs(z - 1.0755) < 1e-4 ||
              std::abs(z - 1.1105) < 1e-4)
      << z;
  EXPECT_TRUE(placed.contains("other_grasp"));
}

TEST(Library, OutOfReachBookIsHandedOverByTheLibrarian) {
  // book2 lies at the back of the shelf top: symbolically the PR2 may pick it (it stands at
  // the shelf), geometrically its arm does not reach; the librarian does, and hands it over.
  test::Geo g = library();
  SearchResult r = test::plan(g, "BringBook(book2, H1)");
  EXPECT_EQ(test::actions(*g.model, r),
            "Navigate(PR2, entrance, shelf_front) Pick(H2, book2, shelf) Give(H2, book2, PR2) "
            "Navigate(PR2, shelf_front, member_side) Give(PR2, book2, H1)");
  // Where the plan has the PR2 stand, its own pick fails geometrically.
  GeometricWorld w(test::sceneFile("examples/library/scene.json"));
  const int pr2 = w.requireAgent("PR2");
  w.setBase(pr2, *w.locations()[size_t(w.requireLocation("shelf_front"))].pose);
  TaskResult own = pickTask(w, pr2, w.requireObject("book2"));
  EXPECT_FALSE(own.ok);
  EXPECT_NE(own.reason.find("out of reach"), std::string::npos) << own.reason;
  // Symbolically alone (every predicate true) the robot would have picked it itself.
  FunctionRegistry plain;
  for (const char* name : {"canNavigate", "canPick", "canGive", "canMakeAccessible"})
    plain.addSimple(name, BaseKind::Bool, -1, [](std::span<const Value>) { return 1.0; });
  plain.addSimple("pathLength", BaseKind::Number, 3, [](std::span<const Value>) { return 1.0; });
  ModelInput in;
  in.domainText = test::source("examples/library/library.hatp");
  in.states.push_back({"problem.hatp", test::source("examples/library/problem.hatp")});
  auto symbolic = compileModel(in, plain);
  State state(*symbolic);
  SearchOptions o;
  o.mode = SearchMode::First;
  SearchResult s = search(*symbolic, state, compileGoal(*symbolic, "BringBook(book2, H1)"), o);
  EXPECT_EQ(test::actions(*symbolic, s),
            "Navigate(PR2, entrance, shelf_front) Pick(PR2, book2, shelf) "
            "Navigate(PR2, shelf_front, member_side) Give(PR2, book2, H1)");
}

TEST(Library, StrategyOnePlansTheScenariosToo) {
  for (int strategy : {1}) {
    AdapterOptions o;
    o.strategy = strategy;
    test::Geo g = library(o);
    const GeometricSnapshot before = g.world->snapshot();
    for (const char* goal : {"BringBook(book1, H1)", "BringBook(book2, H1)"}) {
      SearchResult r = test::plan(g, goal);
      EXPECT_TRUE(r.plan) << "strategy " << strategy << ", " << goal << ": "
                          << test::actions(*g.model, r);
      EXPECT_EQ(g.world->snapshot(), before);
    }
  }
}

}  // namespace
}  // namespace hatp::gtp
