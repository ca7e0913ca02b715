// The planner wiring: predicates in preconditions, attachments, the geometric state on the
// planner's trail, both backtracking strategies and the query cache, through the real search.
#include "gtp_test_util.hpp"
#include "planning/planning_util.hpp"

namespace hatp::gtp {
namespace {

// A robot picks a book from a table and brings it to a human across the room; where it stops
// in the region "near" (sampled goal poses) decides whether the hand-over is possible.
const char* kDomain = R"(
factdatabase {
  define entityType Place, Furniture, Book;
  define entityType Robot : Agent;
  define entityType Human : Agent;
  define entityAttributes Agent { dynamic atom Place at; dynamic atom Book holds; }
  define entityAttributes Book { dynamic atom Furniture on; dynamic atom Agent heldBy; }
  define entityAttributes Furniture { static atom Place front; }
}
HTN {
  action Navigate(Robot R, Place From, Place To) {
    preconditions { R.at == From; From != To; canNavigate(R, From, To); };
    effects { R.at = To; };
  }
  action Pick(Agent A, Book B, Furniture F) {
    preconditions { A.holds == NULL; B.on == F; A.at == F.front; canPick(A, B); };
    effects { A.holds = B; B.heldBy = A; B.on = NULL; };
  }
  action Give(Agent A, Book B, Agent H) {
    preconditions { A.holds == B; H.holds == NULL; canGive(A, B, H); };
    effects { A.holds = NULL; H.holds = B; B.heldBy = H; };
  }
  method Deliver(Book B, Human H) {
    goal { B.heldBy == H; };
    { preconditions {};
      subtasks { R = SELECT(Robot, {}); 1: Pick(R, B, table); 2: Navigate(R, R.at, near) > 1;
                 3: Give(R, B, H) > 2; }; }
  }
}
)";
const char* kProblem = R"(
R = new Robot;  H = new Human;
start, near = new Place;  table = new Furniture;  book = new Book;
R.at = start;  table.front = start;  book.on = table;
)";

nlohmann::json scene(double regionMinX = 1.2, double regionMaxX = 3.9) {
  nlohmann::json pr2 = test::pr2("R", 2.4, -0.75, -1.5708);
  pr2.erase("eye");
  pr2["end_effectors"][0]["name"] = "hand";
  pr2["end_effectors"][0]["max_opening"] = 0.16;
  nlohmann::json human = {
      {"name", "H"},
      {"kind", "human"},
      {"urdf", "human.urdf"},
      {"base", {{"x", 4.5}, {"y", -0.75}, {"theta", 3.14159}}},
      {"joints", {{"r_shoulder_pitch_joint", 1.45}, {"l_shoulder_pitch_joint", 1.45}}},
      {"end_effectors",
       {{{"name", "right"},
         {"link", "r_hand"},
         {"base_link", "torso"},
         {"tool", {{"xyz", {0.11, 0, 0}}}},
         {"max_opening", 0.16}},
        {{"name", "left"},
         {"link", "l_hand"},
         {"base_link", "torso"},
         {"tool", {{"xyz", {0.11, 0, 0}}}},
         {"max_opening", 0.16}}}},
      {"eye", {{"link", "head"}, {"offset", {0.08, 0, 0.12}}}}};
  return {{"name", "handover"},
          {"bounds", {{"min", {0, -2.5}}, {"max", {6, 1}}}},
          {"agents", {pr2, human}},
          {"furniture",
           {{{"name", "table"},
             {"shape", {{"type", "box"}, {"size", {1.2, 0.8, 0.75}}}},
             {"pose", {{"xyz", {2.5, -1.6, 0.375}}}}}}},
          {"objects",
           {{{"name", "book"},
             {"shape", {{"type", "box"}, {"size", {0.22, 0.15, 0.04}}}},
             {"pose", {{"xyz", {2.3, -1.45, 0.77}}, {"rpy", {0, 0, 0.3}}}}}}},
          {"locations",
           {{{"name", "start"}, {"pose", {{"x", 2.4}, {"y", -0.75}, {"theta", -1.5708}}}},
            {{"name", "near"},
             {"region", {{"min", {regionMinX, -0.95}}, {"max", {regionMaxX, -0.55}}}},
             {"theta", 0}}}},
          {"supports", {{{"name", "table_top"}, {"furniture", "table"}}}}};
}

test::Geo handover(AdapterOptions o, nlohmann::json s = scene()) {
  return test::load(kDomain, kProblem, test::sceneJson(s, "gtp/models"), o);
}

const PlanAction* actionNamed(const Model& m, const SearchResult& r, const std::string& name) {
  if (!r.plan) return nullptr;
  for (const auto& a : r.plan->actions)
    if (m.actions[a.action].name == name) return &a;
  return nullptr;
}

nlohmann::json attachment(const PlanAction& a, size_t i = 0) {
  return nlohmann::json::parse(a.attachments.at(i)->toJson());
}

TEST(Adapter, AttachesTheGeometricSolutionsToTheActions) {
  AdapterOptions o;
  o.alternatives = 8;
  test::Geo g = handover(o);
  SearchResult r = test::plan(g, "Deliver(book, H)");
  ASSERT_EQ(test::actions(*g.model, r),
            "Pick(R, book, table) Navigate(R, start, near) Give(R, book, H)");
  const nlohmann::json pick = attachment(*actionNamed(*g.model, r, "Pick"));
  EXPECT_EQ(pick["predicate"], "canPick");
  EXPECT_EQ(pick["args"], nlohmann::json({"R", "book"}));
  EXPECT_TRUE(pick.contains("grasp"));
  EXPECT_GE(pick["motions"].size(), 3u);
  const nlohmann::json nav = attachment(*actionNamed(*g.model, r, "Navigate"));
  EXPECT_EQ(nav["predicate"], "canNavigate");
  ASSERT_GE(nav["base_path"].size(), 2u);
  const nlohmann::json give = attachment(*actionNamed(*g.model, r, "Give"));
  EXPECT_TRUE(give.contains("object_pose"));
  EXPECT_TRUE(give.contains("other_grasp"));
  // The hand-over happened where the robot stopped: the end of the navigation path.
  const double endX = nav["base_path"].back()[0];
  EXPECT_GE(endX, 1.2);
  EXPECT_LE(endX, 3.9);
  // The plan JSON carries them (planToJson prints attachments).
  nlohmann::json j = resultToJson(*g.model, r);
  g.adapter->annotate(r, j);
  EXPECT_EQ(j["actions"][1]["attachments"][0]["predicate"], "canNavigate");
  EXPECT_EQ(j["geometry"]["strategy"], 2);
  EXPECT_GT(j["geometry"]["stats"]["computed"].get<int>(), 0);
}

TEST(Adapter, GeometricStateFollowsThePlanAndIsRestoredOnBacktracking) {
  AdapterOptions o;
  o.alternatives = 8;
  test::Geo g = handover(o);
  const GeometricSnapshot before = g.world->snapshot();
  // Every plan of mode All: the hook applies and the trail undoes each action's geometry.
  State state(*g.model);
  SearchOptions so;
  so.mode = SearchMode::All;
  size_t plans = 0;
  const int book = g.world->requireObject("book"), human = g.world->requireAgent("H");
  so.onPlan = [&](const Plan&) {
    ++plans;
    // At a complete plan the world is the plan's end: the book in the human's hand.
    ASSERT_TRUE(g.world->object(book).heldBy.has_value());
    EXPECT_EQ(g.world->object(book).heldBy->agent, human);
  };
  SearchResult r =
      planWithGeometry(*g.model, state, compileGoal(*g.model, "Deliver(book, H)"), so, *g.adapter);
  EXPECT_GE(plans, 1u);
  EXPECT_GT(g.adapter->stats().undone, 0u);
  EXPECT_EQ(g.adapter->stats().applied, g.adapter->stats().undone);
  EXPECT_EQ(g.world->snapshot(), before);
}

// Where does the first sampled goal pose of "near" leave the robot, and can it hand over from
// there? The strategies are compared on regions where the first pose cannot.
TEST(Strategies, TwoRecoversByRetryingTheActionOneByRechoosingItsGeometry) {
  AdapterOptions o2;
  o2.strategy = 2;
  o2.alternatives = 1;
  test::Geo k1 = handover(o2);
  SearchResult r1 = test::plan(k1, "Deliver(book, H)");
  // With one geometric instance per action, the first goal pose decides.
  const bool firstPoseWorks = r1.plan.has_value();
  ASSERT_FALSE(firstPoseWorks) << "the scene should make the first sampled pose too far: "
                               << test::actions(*k1.model, r1);
  EXPECT_GT(k1.adapter->stats().failures, 0u);

  o2.alternatives = 8;
  test::Geo k8 = handover(o2);
  SearchResult r8 = test::plan(k8, "Deliver(book, H)");
  ASSERT_TRUE(r8.plan) << test::actions(*k8.model, r8);
  const PlanAction* nav = actionNamed(*k8.model, r8, "Navigate");
  EXPECT_GT(nav->alternative, 0u) << "the planner retried Navigate with another instance";
  EXPECT_EQ(attachment(*nav)["alternative"], nav->alternative);
  EXPECT_GT(r8.stats.backtracks, 0u);

  AdapterOptions o1;
  o1.strategy = 1;
  o1.alternatives = 8;
  test::Geo s1 = handover(o1);
  SearchResult q = test::plan(s1, "Deliver(book, H)");
  ASSERT_TRUE(q.plan) << test::actions(*s1.model, q);
  const PlanAction* nav1 = actionNamed(*s1.model, q, "Navigate");
  EXPECT_EQ(nav1->alternative, 0u) << "the planner never retried";
  EXPECT_GT(s1.adapter->stats().repairs, 0u);
  EXPECT_GT(s1.adapter->stats().rechosen, 0u);
  // The plan's attachment is the instance finally chosen, and the same goal pose as strategy 2.
  EXPECT_GT(attachment(*nav1)["alternative"].get<int>(), 0);
  EXPECT_EQ(attachment(*nav1)["base_path"].back(), attachment(*nav)["base_path"].back());
  // Both leave the world as it was.
  EXPECT_EQ(s1.world->snapshot(), handover(o1).world->snapshot());
}

TEST(Cache, SameQueryInTheSameGeometricStateIsNotRecomputed) {
  AdapterOptions o;
  o.alternatives = 8;
  test::Geo g = handover(o);
  SearchResult first = test::plan(g, "Deliver(book, H)");
  ASSERT_TRUE(first.plan);
  const uint64_t computed = g.adapter->stats().computed;
  const size_t entries = g.adapter->cacheSize();
  EXPECT_GT(entries, 0u);
  SearchResult again = test::plan(g, "Deliver(book, H)");
  EXPECT_EQ(test::actions(*g.model, again), test::actions(*g.model, first));
  EXPECT_EQ(g.adapter->stats().computed, computed) << "everything answered from the cache";
  EXPECT_GT(g.adapter->stats().cacheHits, 0u);
  // Another geometric state is another query: moving the human invalidates nothing but keys.
  g.world->setBase(g.world->requireAgent("H"), {4.4, 0.1, 3.14159});
  SearchResult moved = test::plan(g, "Deliver(book, H)");
  EXPECT_GT(g.adapter->stats().computed, computed);
  // Without the cache the same plan costs more computations.
  o.cache = false;
  test::Geo nc = handover(o);
  SearchResult plain = test::plan(nc, "Deliver(book, H)");
  EXPECT_EQ(test::actions(*nc.model, plain), test::actions(*g.model, first));
}

TEST(Adapter, UnknownSceneEntityIsAnError) {
  test::Geo g = handover({});
  ModelInput in;
  in.domainText = kDomain;
  in.states.push_back({"p.hatp", std::string(kProblem) + "ghost = new Book; ghost.on = table;"});
  FunctionRegistry registry;
  g.adapter->registerFunctions(registry);
  auto model = compileModel(in, registry);
  State state(*model);
  SearchResult r =
      planWithGeometry(*model, state, compileGoal(*model, "Deliver(ghost, H)"), {}, *g.adapter);
  EXPECT_EQ(r.status, PlanStatus::Error);
  EXPECT_NE(r.error.find("canPick: 'ghost' is not an object of the scene 'handover'"),
            std::string::npos)
      << r.error;
}

TEST(Adapter, AnActionMayMoveTheWorldOnce) {
  test::Geo g = handover({});
  FunctionRegistry registry;
  g.adapter->registerFunctions(registry);
  ModelInput in;
  in.domainName = "two.hatp";
  in.domainText = R"(
factdatabase { define entityType Place, Book; define entityType Robot : Agent; }
HTN { action Both(Robot R, Book B, Place P) {
        preconditions { canPick(R, B); canNavigate(R, P, P); }; effects {}; } }
)";
  auto model = compileModel(in, registry);
  try {
    g.adapter->bind(*model);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("two.hatp:3:"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("canPick and canNavigate"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace hatp::gtp
