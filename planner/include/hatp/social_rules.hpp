#pragma once
// Social rules (HATP paper, "HATP in an HRI context"): the domain's `socialRules` blocks
// (docs/language.md, "Social rules"), compiled into Model::socialRules, judged during the
// search by a SocialRulesJudge.
//
// What is judged when. The paper filters complete plans after the search; here every rule
// whose measure can only grow as actions are appended is also judged on partial plans:
//   - undesirable sequences: a match ends at some action and stays a match;
//   - undesirable states `at every step`: a step where the condition held stays so;
//   - intricacy: the links among the first k actions of a plan are the same in every
//     extension (orderings only go forward, and the transitive reduction restricted to a
//     prefix is the reduction of the prefix), so the count of links only grows;
//   - wasted time with an absolute bound on `waiting` or `idle`: earliest start times of
//     earlier actions do not depend on later ones, so an agent's gaps only grow.
// A hard rule among these prunes the prefix that violates it (acceptPrefix); a soft one adds
// weight x violations so far to a lower bound on the penalty (prefixPenalty), which branch
// and bound uses. The others (undesirable states at the end, wasted time as a share of the
// makespan or `unoccupied`, effort balance) are judged on complete plans only (judgePlan):
// a violated hard rule rejects the plan and the search goes on; soft penalties are added to
// the plan's cost, so the returned plan is the least-cost one, penalties included, among
// those that satisfy the hard rules.
//
// Penalties: a soft rule adds weight x violations, where violations are the matches of a
// sequence; the steps where an `every step` state holds (1 for `at end`); the links over the
// bound of an intricacy rule; the agents over the bound of a wasted-time rule (1 with
// `total`); 1 for an effort balance out of tolerance.
//
// Per-request overrides (JSON, all keys optional):
//   {"disable": ["Rule", ...] or "*",  "enable": ["Rule", ...] or "*",
//    "rules": {"Rule": {"enabled": bool, "hard": bool, "penalty": number (makes it soft),
//                       "max": number (wasted time in time units; intricacy: links),
//                       "max_share": number in [0,1] (wasted time, share of the makespan),
//                       "tolerance": number in [0,1] (effort balance),
//                       "within": number or "any" (sequences),
//                       "at": "end" | "every_step" (states)}},
//    "online": bool (judge partial plans; default true),
//    "add": "rule text" or ["rule text", ...]}
// "add" holds rules in the language's syntax; they must be compiled into the model
// (addRequestRules puts them into ModelInput::socialRules) before the judge is built, and can
// then be overridden like the domain's. "hard": false without a penalty makes the weight 1.
//
// The judge relies on the search's depth-first order: acceptPrefix is called after each
// action with the whole partial plan, and a prefix of length k is always an extension of the
// last one of length k-1 it was given (SearchOptions::judge does so). Build one judge per
// search (its initial state is the search's); its counters are those of the searches it saw.
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "hatp/model.hpp"
#include "hatp/search.hpp"
#include "hatp/state.hpp"

namespace hatp {

// Is `agent` one of the agents `selector` names?
bool selectsAgent(const Model& model, const AgentSelector& selector, EntityId agent);

// "wasted_time", "effort_balance", "intricacy", "undesirable_sequence", "undesirable_state".
const char* socialRuleKindName(SocialRuleKind kind);

// Can the rule be judged on partial plans (see above)?
bool judgedOnPrefixes(const SocialRule& rule);

// The model's rules with the overrides applied. Throws std::invalid_argument naming an
// unknown rule, key or a bad value.
std::vector<SocialRule> applyRuleOverrides(const Model& model, const nlohmann::json& overrides);

// Adds the overrides' "add" texts (if any) to the rule texts compiled with the model.
void addRequestRules(ModelInput& input, const nlohmann::json& overrides);

// One rule's measure on one complete plan.
struct RuleScore {
  double value = 0;  // matches, steps, links, time units, or the largest share deviation
  double bound = 0;  // value must not exceed it (0 for sequences and states)
  bool satisfied = true;
  uint32_t violations = 0;
  double penalty = 0;                                // soft and enabled rules: weight x violations
  nlohmann::json detail = nlohmann::json::object();  // per agent, matches, links, steps
};

struct RuleCounters {
  uint64_t rejectedPrefixes = 0;  // partial plans pruned for violating this (hard) rule
  uint64_t rejectedPlans = 0;     // complete plans rejected for violating it
  uint64_t penalisedPlans = 0;    // complete plans this soft rule added a penalty to
};

class SocialRulesJudge final : public PlanJudge {
 public:
  // `initial` is the state the search starts from (copied). Throws std::invalid_argument for
  // bad overrides.
  SocialRulesJudge(const Model& model, const State& initial,
                   const nlohmann::json& overrides = nullptr);
  ~SocialRulesJudge() override;

  bool acceptPrefix(std::span<const StepView> steps, const State& state) override;
  std::optional<double> judgePlan(const Plan& plan, const State& finalState) override;
  double prefixPenalty() const override;
  const std::string* lastRejectedRule() const override {
    return lastRejected_ < rules_.size() ? &rules_[lastRejected_].name : nullptr;
  }
  // Online, every enabled rule hard and an undesirable state or sequence (a sequence counted
  // `on` a variable needs it in every step of its pattern): the last steps a match of each
  // sequence can still reach back to.
  bool keysContinuation() const override;
  void appendContinuationKey(std::span<const StepView> steps,
                             std::vector<Value>& out) const override;

  const Model& model() const { return model_; }
  const std::vector<SocialRule>& rules() const { return rules_; }
  const std::vector<RuleCounters>& counters() const { return counters_; }
  bool online() const { return online_; }
  void setOnline(bool online) { online_ = online; }
  uint64_t rejectedPrefixes() const { return rejectedPrefixes_; }  // candidates, all rules
  uint64_t rejectedPlans() const { return rejectedPlans_; }

  // Every rule's score on a complete plan, disabled ones included (their penalty is 0),
  // computed from scratch: a replay from the initial state, and analysePlan when a rule
  // needs the schedule or the links. `finalState` (when given) is used for `at end` states.
  std::vector<RuleScore> score(const Plan& plan, const State* finalState = nullptr) const;

 private:
  std::vector<RuleScore> scoreRules(const Plan& plan, const State* finalState,
                                    bool enabledOnly) const;

  struct Prefix;  // incremental measures of the current partial plan
  const Model& model_;
  State initial_;
  std::vector<SocialRule> rules_;
  std::vector<RuleCounters> counters_;
  bool online_ = true;
  uint64_t rejectedPrefixes_ = 0, rejectedPlans_ = 0;
  uint32_t lastRejected_ = kNone;  // the first hard rule the last rejection broke
  std::unique_ptr<Prefix> prefix_;
};

// {"rules": [{"name", "kind", "hard", "mode": "hard"|"soft", "weight" (soft), "enabled",
//   "online" (judged on partial plans), "score": {"value",
//   "bound", "satisfied", "violations", "penalty", ...detail}, "satisfied", "penalty",
//   "rejected", "rejected_prefixes", "rejected_plans", "penalised_plans"}],
//  "humans": [names], "online", "penalty" (total), "rejected_prefixes", "rejected_plans"}.
// Without a plan, scores are null.
nlohmann::json socialRulesReport(const SocialRulesJudge& judge, const Plan* plan);

// Sets planJson["social_rules"] (e.g. on resultToJson's object) to socialRulesReport.
void addSocialRulesReport(nlohmann::json& planJson, const SocialRulesJudge& judge,
                          const Plan* plan);

}  // namespace hatp
