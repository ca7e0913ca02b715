#pragma once
// Belief-aware planning as a PlanningExtension (planning.hpp): the search gets a BeliefTracker
// hook, and the plan's JSON a "beliefs" object (per step divergences, sync actions) with each
// inform action marked "belief_sync" (and "inserted" when the search added it).
#include <map>
#include <memory>
#include <optional>
#include <vector>

#include "hatp/beliefs/analysis.hpp"
#include "hatp/beliefs/belief_model.hpp"
#include "hatp/beliefs/tracker.hpp"
#include "hatp/planning.hpp"

namespace hatp::beliefs {

class BeliefExtension : public PlanningExtension {
 public:
  // `given`: initial beliefs per agent (a session's), replacing the domain's for that agent;
  // the states must outlive prepare().
  explicit BeliefExtension(std::shared_ptr<const BeliefModel> bm,
                           std::map<EntityId, const State*> given = {});

  void prepare(SearchOptions& options, const State& initial) override;
  void annotate(const SearchResult& result, nlohmann::json& out) override;
  // The co-presence orderings the belief reasoning relied on (observationOrderings).
  void requiredOrderings(const Plan& plan, const State& initial,
                         std::vector<CausalLink>& out) override;

  const BeliefTracker* tracker() const { return tracker_.get(); }
  const std::vector<State>& initial() const { return initial_; }

 private:
  std::shared_ptr<const BeliefModel> bm_;
  std::map<EntityId, const State*> given_;
  std::optional<State> world_;
  std::vector<State> initial_;
  std::unique_ptr<BeliefTracker> tracker_;
};

// Adds the belief annotations to a plan's JSON (`out` holds "actions"): used by the extension
// and by callers that plan without it but want the analysis of the plan.
void annotatePlan(const BeliefModel& bm, const State& world, const std::vector<State>& beliefs,
                  const Plan& plan, nlohmann::json& out);

}  // namespace hatp::beliefs
