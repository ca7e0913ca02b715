// The scene description: loading, errors with JSON paths, and the schema agreeing with the
// loader.
#include "hatp/gtp/scene.hpp"

#include <gtest/gtest.h>

#include "gtp_test_util.hpp"
#include "hatp/gtp/world.hpp"

#ifdef HATP_GTP_HAVE_VALIJSON
#include <valijson/adapters/nlohmann_json_adapter.hpp>
#include <valijson/schema.hpp>
#include <valijson/schema_parser.hpp>
#include <valijson/validation_results.hpp>
#include <valijson/validator.hpp>
#endif

namespace hatp::gtp {
namespace {

using nlohmann::json;

TEST(Scene, LoadsTheLibraryScene) {
  SceneDesc s = loadSceneFile(test::gtpDir() / "scenes/library.json");
  EXPECT_EQ(s.name, "library");
  ASSERT_EQ(s.agents.size(), 2u);
  EXPECT_EQ(s.agents[0].name, "PR2");
  EXPECT_EQ(s.agents[1].kind, "human");
  EXPECT_NE(s.agents[0].urdfText.find("pr2_like"), std::string::npos);
  EXPECT_EQ(s.furniture.size(), 4u);
  EXPECT_EQ(s.objects.size(), 3u);
  EXPECT_EQ(s.locations.size(), 4u);
  EXPECT_TRUE(s.locations[3].pose == std::nullopt);
  EXPECT_EQ(s.supports.size(), 2u);
  ASSERT_TRUE(s.bounds.has_value());
  EXPECT_EQ(s.occupancy.boxes.size(), 1u);
  EXPECT_NEAR(s.objects[0].pose.linear()(1, 0), std::sin(0.3), 1e-12);

  GeometricWorld w(s);
  EXPECT_EQ(w.agents().size(), 2u);
  EXPECT_EQ(w.objects().size(), 7u);
  EXPECT_FALSE(w.object(w.requireObject("table1")).movable);
  EXPECT_TRUE(w.object(w.requireObject("book1")).movable);
  const Support& top = w.supports()[size_t(w.supportIndex("table1_top"))];
  EXPECT_NEAR(top.max.x(), 0.55, 1e-12);
  EXPECT_NEAR(top.min.y(), -0.35, 1e-12);
  EXPECT_NEAR(top.z, 0.375, 1e-12);
  EXPECT_GT(w.occupancy().occupiedCount(), 0u);
  for (int a = 0; a < 2; ++a) {
    CollisionReport r;
    EXPECT_FALSE(w.agentInCollision(a, &r)) << w.collision().describe(r);
  }
  EXPECT_EQ(w.agent(0).effectors[0].chain.dof(), 7u);
  EXPECT_NEAR(w.agent(0).joints[w.agent(0).model->variableIndex("torso_lift_joint")], 0.1, 0);
  EXPECT_NEAR(w.agent(1).base.theta, 3.14159, 1e-12);
}

TEST(Scene, DefaultBoundsCoverEverything) {
  json scene = {{"agents", nlohmann::json::array({test::pr2("R", -2, 1)})},
                {"furniture", nlohmann::json::array({test::box("t", 1, 1, 1, 3, 0, 0.5)})}};
  auto w = test::makeWorld(scene);
  EXPECT_NEAR(w->bounds().min().x(), -3.0, 1e-9);
  EXPECT_NEAR(w->bounds().max().x(), 4.5, 1e-9);
  EXPECT_NEAR(w->bounds().min().y(), -1.5, 1e-9);
  EXPECT_NEAR(w->bounds().max().y(), 2.0, 1e-9);
}

struct BadScene {
  const char* label;
  json scene;
  const char* path;
  const char* message;
};

std::vector<BadScene> structuralErrors() {
  json pr2 = test::pr2("R", 0, 0);
  json badBase = pr2;
  badBase["base"]["x"] = "0";
  json unknownJointKey = pr2;
  unknownJointKey["end_effectors"][0]["tip"] = "x";
  json noUrdf = pr2;
  noUrdf.erase("urdf");
  json missingFile = pr2;
  missingFile["urdf"] = "robots/none.urdf";
  json badKind = pr2;
  badKind["kind"] = "android";
  return {
      {"number as string",
       {{"agents", {badBase}}},
       "/agents/0/base/x",
       "expected a number, found a string"},
      {"unknown property",
       {{"furniture", {{{"name", "t"}, {"shape", {{"type", "box"}, {"sise", {1, 1, 1}}}}}}}},
       "/furniture/0/shape/sise",
       "unknown property 'sise' (expected one of: type, size)"},
      {"unknown end effector key",
       {{"agents", {unknownJointKey}}},
       "/agents/0/end_effectors/0/tip",
       "unknown property 'tip'"},
      {"missing shape",
       {{"objects", {{{"name", "b"}}}}},
       "/objects/0",
       "missing required property 'shape'"},
      {"unknown shape",
       {{"objects", {{{"name", "b"}, {"shape", {{"type", "cone"}}}}}}},
       "/objects/0/shape/type",
       "unknown shape type 'cone'"},
      {"negative size",
       {{"furniture", nlohmann::json::array({test::box("t", 1, -1, 1, 0, 0, 0)})}},
       "/furniture/0/shape/size/1",
       "expected a positive size"},
      {"duplicate name",
       {{"furniture", nlohmann::json::array({test::box("t", 1, 1, 1, 0, 0, 0)})},
        {"objects", nlohmann::json::array({test::box("t", 1, 1, 1, 0, 0, 0)})}},
       "/objects/0/name",
       "duplicate name 't' (also at /furniture/0)"},
      {"support without furniture",
       {{"supports", {{{"name", "top"}, {"furniture", "desk"}}}}},
       "/supports/0/furniture",
       "no furniture named 'desk'"},
      {"support on a cylinder",
       {{"furniture",
         {{{"name", "c"}, {"shape", {{"type", "cylinder"}, {"radius", 0.3}, {"length", 0.7}}}}}},
        {"supports", {{{"name", "top"}, {"furniture", "c"}}}}},
       "/supports/0/furniture",
       "support surfaces need box furniture"},
      {"no urdf", {{"agents", {noUrdf}}}, "/agents/0", "missing 'urdf' (a file) or 'urdf_text'"},
      {"urdf not found",
       {{"agents", {missingFile}}},
       "/agents/0/urdf",
       "file 'robots/none.urdf' not found"},
      {"bad kind", {{"agents", {badKind}}}, "/agents/0/kind", "expected \"robot\" or \"human\""},
      {"pose and region",
       {{"locations",
         {{{"name", "l"},
           {"pose", {{"x", 0}, {"y", 0}}},
           {"region", {{"min", {0, 0}}, {"max", {1, 1}}}}}}}},
       "/locations/0",
       "give either 'pose' or 'region', not both"},
      {"empty region",
       {{"locations", {{{"name", "l"}, {"region", {{"min", {0, 0}}, {"max", {1, 0}}}}}}}},
       "/locations/0/region/max",
       "each 'max' must be greater than 'min'"},
      {"short vector",
       {{"objects",
         {{{"name", "b"},
           {"shape", {{"type", "sphere"}, {"radius", 0.1}}},
           {"pose", {{"xyz", {1, 2}}}}}}}},
       "/objects/0/pose/xyz",
       "expected an array of 3 numbers"},
      {"zero quaternion",
       {{"objects",
         {{{"name", "b"},
           {"shape", {{"type", "sphere"}, {"radius", 0.1}}},
           {"pose", {{"quaternion", {0, 0, 0, 0}}}}}}}},
       "/objects/0/pose/quaternion",
       "zero length"},
      {"agents not an array",
       {{"agents", {{"name", "R"}}}},
       "/agents",
       "expected an array, found an object"},
      {"unknown top-level key",
       {{"robots", json::array()}},
       "/robots",
       "unknown property 'robots'"},
  };
}

TEST(Scene, StructuralErrorsNameTheJsonPath) {
  for (const BadScene& b : structuralErrors()) {
    SCOPED_TRACE(b.label);
    try {
      parseScene(b.scene, test::options());
      ADD_FAILURE() << "accepted";
    } catch (const SceneError& e) {
      EXPECT_EQ(e.path(), b.path) << e.what();
      EXPECT_NE(e.message().find(b.message), std::string::npos) << e.what();
      EXPECT_EQ(std::string(e.what()).rfind("scene: " + std::string(b.path) + ": ", 0), 0u)
          << e.what();
    }
  }
}

TEST(Scene, ModelErrorsNameTheJsonPathToo) {
  struct Case {
    const char* label;
    std::function<void(json&)> edit;
    const char* path;
    const char* message;
  };
  const Case cases[] = {
      {"unknown joint", [](json& a) { a["joints"]["elbow"] = 0.3; }, "/agents/0/joints/elbow",
       "model 'pr2_like' has no joint 'elbow'"},
      {"fixed joint", [](json& a) { a["joints"]["r_gripper_palm_joint"] = 0.3; },
       "/agents/0/joints/r_gripper_palm_joint", "joint 'r_gripper_palm_joint' is fixed"},
      {"out of limits", [](json& a) { a["joints"]["r_elbow_flex_joint"] = 0.5; },
       "/agents/0/joints/r_elbow_flex_joint", "value 0.5 outside the limits [-2.3213, 0]"},
      {"posture out of limits", [](json& a) { a["navigation_joints"]["torso_lift_joint"] = 1.0; },
       "/agents/0/navigation_joints/torso_lift_joint", "outside the limits"},
      {"unknown tip link", [](json& a) { a["end_effectors"][0]["link"] = "claw"; },
       "/agents/0/end_effectors/0/link", "has no link 'claw'"},
      {"chain not on a branch",
       [](json& a) { a["end_effectors"][0]["base_link"] = "head_tilt_link"; },
       "/agents/0/end_effectors/0", "is not an ancestor"},
      {"unknown eye link", [](json& a) { a["eye"]["link"] = "camera"; }, "/agents/0/eye/link",
       "has no link 'camera'"},
      {"unknown collision pair",
       [](json& a) {
         a["disable_collisions"] = json::array({json::array({"base_link", "wheel"})});
       },
       "/agents/0/disable_collisions/0/1", "has no link 'wheel'"},
      {"bad urdf text",
       [](json& a) {
         a.erase("urdf");
         a["urdf_text"] = "<robot name='broken'><link name='a'/>";
       },
       "/agents/0/urdf_text", "does not parse"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.label);
    json agent = test::pr2("R", 0, 0);
    c.edit(agent);
    json scene = {{"agents", {agent}}};
    try {
      test::makeWorld(scene);
      ADD_FAILURE() << "accepted";
    } catch (const SceneError& e) {
      EXPECT_EQ(e.path(), c.path) << e.what();
      EXPECT_NE(e.message().find(c.message), std::string::npos) << e.what();
    }
  }
}

TEST(Scene, InvalidJsonTextAndMissingFiles) {
  try {
    parseSceneText("{\"agents\": [", test::options());
    FAIL();
  } catch (const SceneError& e) {
    EXPECT_EQ(e.path(), "");
    EXPECT_NE(std::string(e.what()).find("scene: /: invalid JSON"), std::string::npos) << e.what();
  }
  // Found by fuzz/targets/scene_json.cpp: a number past the double range threw nlohmann's
  // out_of_range, not a SceneError.
  try {
    loadSceneFile(test::gtpDir() / "tests" / "scenes" / "number_overflow.json");
    FAIL();
  } catch (const SceneError& e) {
    EXPECT_EQ(e.path(), "");
    EXPECT_NE(std::string(e.what()).find("number overflow"), std::string::npos) << e.what();
  }
  EXPECT_THROW(loadSceneFile("/nonexistent/scene.json"), SceneError);
  json scene = {{"occupancy", {{"file", "nowhere.bt"}}}};
  try {
    parseScene(scene, test::options());
    FAIL();
  } catch (const SceneError& e) {
    EXPECT_EQ(e.path(), "/occupancy/file");
  }
}

#ifdef HATP_GTP_HAVE_VALIJSON
class SchemaTest : public testing::Test {
 protected:
  void SetUp() override {
    document_ = json::parse(test::readText(test::gtpDir() / "../schemas/scene.schema.json"));
    valijson::SchemaParser parser;
    valijson::adapters::NlohmannJsonAdapter adapter(document_);
    parser.populateSchema(adapter, schema_);
  }
  bool valid(const json& doc) {
    valijson::Validator validator(valijson::Validator::kStrongTypes);
    valijson::adapters::NlohmannJsonAdapter adapter(doc);
    return validator.validate(schema_, adapter, nullptr);
  }
  json document_;
  valijson::Schema schema_;
};

TEST_F(SchemaTest, AcceptsTheScenesTheLoaderAccepts) {
  EXPECT_TRUE(valid(json::parse(test::readText(test::gtpDir() / "scenes/library.json"))));
  json scene = {{"agents", {test::pr2("R", 0, 0), test::human("H", 1, 1, 2)}},
                {"furniture", nlohmann::json::array({test::wall("w", 0, 0, 2, 0)})},
                {"locations",
                 {{{"name", "l"}, {"region", {{"min", {0, 0}}, {"max", {1, 1}}}}, {"theta", 1}}}},
                {"occupancy", {{"resolution", 0.1}, {"points", {{1, 2, 3}}}}}};
  EXPECT_TRUE(valid(scene));
  EXPECT_NO_THROW(parseScene(scene, test::options()));
}

TEST_F(SchemaTest, RejectsWhatTheLoaderRejects) {
  for (const BadScene& b : structuralErrors()) {
    // These are beyond a schema: references between entries, files on disk, ordering of bounds.
    std::string label = b.label;
    if (label == "duplicate name" || label == "support without furniture" ||
        label == "support on a cylinder" || label == "urdf not found" || label == "empty region" ||
        label == "zero quaternion")
      continue;
    EXPECT_FALSE(valid(b.scene)) << label;
  }
}
#endif

}  // namespace
}  // namespace hatp::gtp
