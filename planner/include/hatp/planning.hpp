#pragma once
// One planning run the way the command line and the server do it: the search judged by the
// domain's social rules (with a request's overrides), then the team view of the plan (streams,
// causal links, schedule, per-agent metrics) and the rules' report, as one JSON object.
//
// Modules that plug into a run (belief tracking, geometry) implement PlanningExtension: they
// add hooks to the search before it starts and fields to the plan's JSON after it ends. The
// planner knows nothing of them beyond this interface.
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "hatp/functions.hpp"
#include "hatp/model.hpp"
#include "hatp/search.hpp"
#include "hatp/state.hpp"
#include "hatp/streams.hpp"

namespace hatp {

class SocialRulesJudge;

class PlanningExtension {
 public:
  virtual ~PlanningExtension() = default;
  // The lifecycle, in this order: registerFunctions before the domain is compiled (the
  // evaluable functions the extension answers), bind once the model is compiled, then per
  // search prepare and annotate. Extensions that add no functions keep the defaults.
  virtual void registerFunctions(FunctionRegistry& registry) { (void)registry; }
  // Throws std::invalid_argument when the model cannot be served (the message names why).
  virtual void bind(const Model& model) { (void)model; }
  // Called once before the search starts from `initial`: add hooks (or a judge, if none is
  // set) to `options`. The extension outlives the search.
  virtual void prepare(SearchOptions& options, const State& initial) = 0;
  // Called once after the search, with the JSON object about to be returned.
  virtual void annotate(const SearchResult& result, nlohmann::json& out) = 0;
  // Orderings of the plan found that the extension's reasoning relied on beyond the actions'
  // reads and writes (analysePlan's `required`): executing the plan in an order that breaks
  // one would void that reasoning. Appended to `out`; none by default.
  virtual void requiredOrderings(const Plan& plan, const State& initial,
                                 std::vector<CausalLink>& out) {
    (void)plan, (void)initial, (void)out;
  }
};

struct PlanningRequest {
  SearchOptions search;  // `judge` is set by planForTeam when the domain has social rules
  // Social rules: null judges with the domain's rules as declared; false judges none; an
  // object holds overrides (see social_rules.hpp; "add" texts must already be compiled into
  // the model, see addRequestRules).
  nlohmann::json socialRules = nullptr;
  std::vector<PlanningExtension*> extensions;
  bool analyseTeam = true;  // streams, links, schedule and metrics of the plan
  // Only the JSON text is wanted (PlanningOutcome::text; `json` stays null): no tree is
  // built. With extensions, which annotate a tree, the text is the annotated tree's dump.
  bool textOnly = false;
};

struct PlanningOutcome {
  SearchResult result;
  nlohmann::json json;                      // resultToJson + team view + "social_rules"
  std::string text;                         // the same as JSON text, with textOnly
  std::unique_ptr<SocialRulesJudge> judge;  // null when no rule was judged
  PlanningOutcome();
  PlanningOutcome(PlanningOutcome&&) noexcept;
  PlanningOutcome& operator=(PlanningOutcome&&) noexcept;
  ~PlanningOutcome();
};

// Throws std::invalid_argument when the social-rule overrides are wrong (an unknown rule, a
// bad value); the message names the key. Call it before queueing a job to answer 400 early.
void checkSocialRules(const Model& model, const nlohmann::json& overrides);

// Plans from `state` (left as given). Throws std::invalid_argument for bad social-rule
// overrides. When the team view cannot be computed (a C++ function that reads the whole
// state behaves differently on replay), the JSON has "streams_error" instead of the view.
PlanningOutcome planForTeam(const Model& model, State& state, const Goal& goal,
                            PlanningRequest request);

}  // namespace hatp
