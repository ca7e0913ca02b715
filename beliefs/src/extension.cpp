#include "hatp/beliefs/extension.hpp"

#include "hatp/beliefs/observation_order.hpp"

namespace hatp::beliefs {

using nlohmann::json;

BeliefExtension::BeliefExtension(std::shared_ptr<const BeliefModel> bm,
                                 std::map<EntityId, const State*> given)
    : bm_(std::move(bm)), given_(std::move(given)) {}

void BeliefExtension::prepare(SearchOptions& options, const State& initial) {
  world_.emplace(initial);
  world_->commit();
  initial_ = initialBeliefs(*bm_, initial, given_);
  tracker_ = std::make_unique<BeliefTracker>(bm_, initial_);
  options.hooks.push_back(tracker_.get());
}

void annotatePlan(const BeliefModel& bm, const State& world, const std::vector<State>& beliefs,
                  const Plan& plan, json& out) {
  BeliefReport report = analysePlanBeliefs(bm, world, beliefs, plan);
  json j = reportToJson(bm, report);
  if (out.contains("actions") && out["actions"].is_array()) {
    json& actions = out["actions"];
    for (size_t i = 0; i < plan.actions.size() && i < actions.size(); ++i) {
      if (bm.informByAction[plan.actions[i].action] >= 0) actions[i]["belief_sync"] = true;
      if (plan.actions[i].inserted) actions[i]["inserted"] = true;
    }
  }
  out["beliefs"] = std::move(j);
}

void BeliefExtension::requiredOrderings(const Plan& plan, const State& initial,
                                        std::vector<CausalLink>& out) {
  std::vector<CausalLink> mine = observationOrderings(*bm_, initial, plan);
  out.insert(out.end(), mine.begin(), mine.end());
}

void BeliefExtension::annotate(const SearchResult& result, json& out) {
  if (!tracker_) return;
  json stats = {{"blocked_actions", tracker_->stats().blocked},
                {"inform_proposals", tracker_->stats().proposals}};
  if (result.plan) {
    try {
      annotatePlan(*bm_, *world_, initial_, *result.plan, out);
    } catch (const EvalError& e) {
      out["beliefs"] = {{"error", e.what()}};
    }
  } else {
    out["beliefs"] = json::object();
  }
  out["beliefs"]["stats"] = stats;
}

}  // namespace hatp::beliefs
