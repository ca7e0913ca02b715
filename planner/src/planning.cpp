#include "hatp/planning.hpp"

#include <stdexcept>

#include "hatp/plan_io.hpp"
#include "hatp/social_rules.hpp"
#include "hatp/streams.hpp"

namespace hatp {

PlanningOutcome::PlanningOutcome() = default;
PlanningOutcome::PlanningOutcome(PlanningOutcome&&) noexcept = default;
PlanningOutcome& PlanningOutcome::operator=(PlanningOutcome&&) noexcept = default;
PlanningOutcome::~PlanningOutcome() = default;

namespace {

bool rulesSwitchedOff(const nlohmann::json& overrides) {
  return overrides.is_boolean() && !overrides.get<bool>();
}

}  // namespace

void checkSocialRules(const Model& model, const nlohmann::json& overrides) {
  if (overrides.is_null() || overrides.is_boolean()) return;
  applyRuleOverrides(model, overrides);
}

PlanningOutcome planForTeam(const Model& model, State& state, const Goal& goal,
                            PlanningRequest request) {
  PlanningOutcome out;
  if (!model.socialRules.empty() && !rulesSwitchedOff(request.socialRules)) {
    nlohmann::json overrides = request.socialRules.is_object() ? request.socialRules : nullptr;
    out.judge = std::make_unique<SocialRulesJudge>(model, state, overrides);
    request.search.judge = out.judge.get();
  }
  for (PlanningExtension* e : request.extensions) e->prepare(request.search, state);

  out.result = search(model, state, goal, request.search);
  out.json = resultToJson(model, out.result);
  if (out.result.plan && request.analyseTeam) {
    try {
      TeamPlan team = analysePlan(model, state, *out.result.plan);
      nlohmann::json view = teamPlanToJson(model, *out.result.plan, team);
      for (auto& [key, value] : view.items()) out.json[key] = std::move(value);
    } catch (const std::exception& e) {
      out.json["streams_error"] = e.what();
    }
  }
  if (out.judge) {
    try {
      addSocialRulesReport(out.json, *out.judge, out.result.plan ? &*out.result.plan : nullptr);
    } catch (const std::exception& e) {
      out.json["social_rules_error"] = e.what();
    }
  }
  for (PlanningExtension* e : request.extensions) e->annotate(out.result, out.json);
  return out;
}

}  // namespace hatp
