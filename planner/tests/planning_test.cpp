// planForTeam: the run the CLI and the server make (social rules, team view, extensions).
#include "hatp/planning.hpp"

#include <gtest/gtest.h>

#include "test_util.hpp"

namespace hatp {
namespace {

std::shared_ptr<const Model> cleanTable() {
  return test::compile(test::readSource("examples/cleantable/cleantable.hatp"),
                       test::readSource("examples/cleantable/problem.hatp"));
}

bool usesHandover(const nlohmann::json& plan) {
  for (const auto& a : plan["actions"])
    if (a["name"] == "GiveObject") return true;
  return false;
}

TEST(Planning, DomainRulesJudgeByDefault) {
  auto m = cleanTable();
  State s(*m);
  PlanningOutcome run = planForTeam(*m, s, compileGoal(*m, "CleanTable(TABLE1)"), {});
  EXPECT_EQ(run.json["cost"], 15);
  EXPECT_TRUE(usesHandover(run.json));
  ASSERT_TRUE(run.json.contains("social_rules"));
  EXPECT_GT(run.json["social_rules"]["rejected_prefixes"].get<uint64_t>(), 0u);
  ASSERT_TRUE(run.judge);
  // The team view comes with it.
  EXPECT_EQ(run.json["streams"].size(), 2u);
  EXPECT_EQ(run.json["schedule"].size(), run.json["actions"].size());
}

TEST(Planning, RulesOffOrOverridden) {
  auto m = cleanTable();
  State s(*m);
  Goal g = compileGoal(*m, "CleanTable(TABLE1)");
  PlanningRequest off;
  off.socialRules = false;
  PlanningOutcome run = planForTeam(*m, s, g, off);
  EXPECT_EQ(run.json["cost"], 14);
  EXPECT_FALSE(usesHandover(run.json));
  EXPECT_FALSE(run.json.contains("social_rules"));
  EXPECT_FALSE(run.judge);

  PlanningRequest soft;
  soft.socialRules = {{"rules", {{"PutDownForHuman", {{"penalty", 0.5}}}}}};
  run = planForTeam(*m, s, g, soft);
  EXPECT_EQ(run.json["cost"], 14.5);  // the put-down plan plus its penalty beats 15
  EXPECT_EQ(run.json["penalty"], 0.5);

  nlohmann::json bad = {{"disable", {"Nope"}}};
  EXPECT_THROW(checkSocialRules(*m, bad), std::invalid_argument);
  PlanningRequest badRequest;
  badRequest.socialRules = bad;
  EXPECT_THROW(planForTeam(*m, s, g, badRequest), std::invalid_argument);
  EXPECT_NO_THROW(checkSocialRules(*m, false));
}

// Counts the actions it saw and writes them into the JSON; vetoes one action by name.
class CountingExtension final : public PlanningExtension, public ActionHook {
 public:
  CountingExtension(const Model& m, std::string veto) : model_(m), veto_(std::move(veto)) {}
  void prepare(SearchOptions& options, const State&) override {
    ++prepared;
    options.hooks.push_back(this);
  }
  void annotate(const SearchResult& result, nlohmann::json& out) override {
    out["counted"] = {{"applied", applied}, {"plan", result.plan ? result.plan->actions.size() : 0}};
  }
  bool afterApply(const StepView& step, State&) override {
    ++applied;
    return model_.actions[step.action].name != veto_;
  }
  int prepared = 0;
  uint64_t applied = 0;

 private:
  const Model& model_;
  std::string veto_;
};

TEST(Planning, ExtensionsHookIntoTheSearchAndAnnotate) {
  auto m = cleanTable();
  State s(*m);
  CountingExtension ext(*m, "GiveObject");
  PlanningRequest request;
  request.socialRules = false;
  request.extensions.push_back(&ext);
  // With handovers vetoed and the rule off, the put-down plan is the only kind left.
  PlanningOutcome run = planForTeam(*m, s, compileGoal(*m, "CleanTable(TABLE1)"), request);
  EXPECT_EQ(ext.prepared, 1);
  EXPECT_GT(ext.applied, 0u);
  EXPECT_FALSE(usesHandover(run.json));
  EXPECT_EQ(run.json["counted"]["plan"], run.json["actions"].size());

  // With the hard rule on as well, no plan is left at all.
  CountingExtension strict(*m, "GiveObject");
  PlanningRequest both;
  both.extensions.push_back(&strict);
  run = planForTeam(*m, s, compileGoal(*m, "CleanTable(TABLE1)"), both);
  EXPECT_EQ(run.json["status"], "no_plan");
  EXPECT_TRUE(run.json["social_rules"]["rules"][0]["score"].is_null());
}

}  // namespace
}  // namespace hatp
