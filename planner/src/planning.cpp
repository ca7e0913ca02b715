#include "hatp/planning.hpp"

#include <optional>
#include <stdexcept>

#include "hatp/json_text.hpp"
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
  // The JSON is written as text; a tree is parsed from it only for those who want one.
  std::string& text = out.text;
  text.reserve(4096 + (out.result.plan ? 512 * out.result.plan->actions.size() : 0));
  JsonText w(text);
  w.beginObject();
  writeResultMembers(w, model, out.result);
  if (out.result.plan && request.analyseTeam) {
    std::optional<TeamPlan> team;
    try {
      std::vector<CausalLink> required;
      for (PlanningExtension* e : request.extensions)
        e->requiredOrderings(*out.result.plan, state, required);
      team = analysePlan(model, state, *out.result.plan, required);
    } catch (const std::exception& e) {
      w.key("streams_error").string(e.what());
    }
    if (team) writeTeamPlanMembers(w, model, *out.result.plan, *team);
  }
  if (out.judge) {
    std::string report;
    try {
      report = socialRulesReport(*out.judge, out.result.plan ? &*out.result.plan : nullptr).dump();
    } catch (const std::exception& e) {
      w.key("social_rules_error").string(e.what());
    }
    if (!report.empty()) w.key("social_rules").raw(report);
  }
  w.endObject();
  if (request.textOnly && request.extensions.empty()) return out;
  out.json = nlohmann::json::parse(text);
  for (PlanningExtension* e : request.extensions) e->annotate(out.result, out.json);
  if (request.textOnly)
    text = out.json.dump();
  else
    text.clear();
  return out;
}

}  // namespace hatp
