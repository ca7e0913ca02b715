// JsonText writes the results' JSON as text; the trees are parsed from it. The text must be
// JSON that nlohmann reads back to the same values, in the key order its dump() writes.
#include "hatp/json_text.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "hatp/planning.hpp"
#include "test_util.hpp"

namespace hatp {
namespace {

using nlohmann::json;

std::string asJson(std::string_view s) {
  std::string out;
  appendJsonString(out, s);
  return out;
}

TEST(JsonText, StringsAreEscapedLikeNlohmann) {
  for (std::string s : {std::string("plain"), std::string("quote \" and \\ backslash"),
                        std::string("tab\tnew\nline\r\b\f"), std::string("nul \0 byte", 10),
                        std::string("\x01\x1f\x7f"),
                        std::string("caf\xC3\xA9 \xE2\x82\xAC \xF0\x9F\x98\x80"), std::string()}) {
    std::string text = asJson(s);
    EXPECT_EQ(json::parse(text).get<std::string>(), s) << text;
    EXPECT_EQ(text, json(s).dump()) << text;
  }
}

TEST(JsonText, InvalidUtf8BecomesTheReplacementCharacter) {
  // A lone continuation byte, a truncated sequence, an overlong form and a UTF-16 surrogate.
  for (std::string s : {"a\x80z", "a\xE2\x82", "\xC0\xAF", "\xED\xA0\x80", "\xF5\x80\x80\x80"}) {
    std::string text = asJson(s);
    json back = json::parse(text);  // throws if the text is not valid UTF-8
    EXPECT_NE(back.get<std::string>().find("\xEF\xBF\xBD"), std::string::npos) << text;
  }
  EXPECT_EQ(json::parse(asJson("a\x80z")).get<std::string>(), "a\xEF\xBF\xBDz");
}

TEST(JsonText, NumbersReadBackTheSame) {
  std::string text;
  JsonText w(text);
  w.beginArray();
  const double doubles[] = {0, 1, -3, 2.5, 0.1, 1.0 / 3, 1e-7, 1e20, -9e15, 123456.789};
  for (double d : doubles) w.number(d);
  w.number(std::nan("")).number(std::numeric_limits<double>::infinity());
  w.integer(-42).integer(std::numeric_limits<uint64_t>::max()).integer(int64_t{-9000000000});
  w.boolean(true).boolean(false).null();
  w.endArray();
  json back = json::parse(text);
  ASSERT_EQ(back.size(), std::size(doubles) + 8);
  for (size_t i = 0; i < std::size(doubles); ++i)
    EXPECT_EQ(back[i].get<double>(), doubles[i]) << text;
  // Whole numbers are integers, like the trees the results used to be.
  EXPECT_TRUE(back[1].is_number_integer());
  EXPECT_TRUE(back[3].is_number_float());
  EXPECT_TRUE(back[10].is_null());
  EXPECT_TRUE(back[11].is_null());
  EXPECT_EQ(back[12].get<int64_t>(), -42);
  EXPECT_EQ(back[13].get<uint64_t>(), std::numeric_limits<uint64_t>::max());
  EXPECT_EQ(back[14].get<int64_t>(), -9000000000);
  EXPECT_EQ(back[15], true);
  EXPECT_EQ(back[16], false);
  EXPECT_TRUE(back[17].is_null());
}

TEST(JsonText, NestedContainersGetTheirCommas) {
  std::string text;
  JsonText w(text);
  w.beginObject();
  w.key("a").beginArray().endArray();
  w.key("b")
      .beginObject()
      .key("x")
      .integer(1)
      .key("y")
      .beginArray()
      .integer(2)
      .integer(3)
      .endArray()
      .endObject();
  w.key("c").raw("{\"z\":null}");
  w.key("d").string("e");
  w.endObject();
  EXPECT_EQ(text, R"({"a":[],"b":{"x":1,"y":[2,3]},"c":{"z":null},"d":"e"})");
}

// The text of a whole planning run (actions, tree, team view, social rules report) holds the
// same values as the tree a run without textOnly gives.
void expectTextIsTheTreesDump(const std::shared_ptr<const Model>& m, const std::string& goal) {
  State s(*m);
  PlanningRequest textOnly;
  textOnly.textOnly = true;
  PlanningOutcome run = planForTeam(*m, s, compileGoal(*m, goal), textOnly);
  ASSERT_FALSE(run.text.empty());
  EXPECT_TRUE(run.json.is_null());
  json tree = json::parse(run.text);
  ASSERT_EQ(tree["status"], "optimal") << run.text.substr(0, 300);
  EXPECT_GT(tree["actions"].size(), 3u);
  EXPECT_TRUE(tree.contains("streams"));
  // The search's time differs between runs: compare everything else with a second run.
  PlanningOutcome again = planForTeam(*m, s, compileGoal(*m, goal), {});
  ASSERT_TRUE(again.text.empty());
  tree["stats"].erase("time_ms");
  tree["stats"].erase("first_plan_ms");
  json other = again.json;
  other["stats"].erase("time_ms");
  other["stats"].erase("first_plan_ms");
  EXPECT_EQ(tree, other);
}

TEST(JsonText, PlanningRunTextIsTheTreesDump) {
  expectTextIsTheTreesDump(test::compile(test::readSource("examples/dwr/dwr.hatp"),
                                         test::readSource("examples/dwr/problem.hatp")),
                           "Transport(C1,P21); Transport(C2,P22)");
  expectTextIsTheTreesDump(test::compile(test::readSource("examples/cleantable/cleantable.hatp"),
                                         test::readSource("examples/cleantable/problem.hatp")),
                           "CleanTable(TABLE1)");
}

}  // namespace
}  // namespace hatp
