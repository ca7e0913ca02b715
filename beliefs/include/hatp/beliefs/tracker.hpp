#pragma once
// Belief states during a search: one State per tracked agent (the robot's knowledge is the
// world itself), updated after every action by the domain's observability rules and restored
// on backtracking through the world's trail. As an ActionHook it also makes each agent act on
// what it believes, and proposes inform actions when a false or unknown belief blocks it.
#include <array>
#include <map>
#include <memory>
#include <vector>

#include "hatp/beliefs/belief_model.hpp"
#include "hatp/eval.hpp"
#include "hatp/search.hpp"
#include "hatp/state.hpp"

namespace hatp::beliefs {

// Kleene (three-valued) evaluation of compiled expressions in an agent's beliefs: a value that
// depends on an unknown fact is kUnknown, and a condition holds only when it is surely true.
// External functions (evaluable predicates) answer from the world, as the robot perceives it.
class BeliefEvaluator {
 public:
  BeliefEvaluator(const Model& model, const State& belief, State& world)
      : m_(model), belief_(belief), world_(world) {}
  Value eval(uint32_t expr, Value* frame);
  bool holds(uint32_t expr, Value* frame) { return expr == kNone || eval(expr, frame) == 1; }
  // When set, receives every (attribute, entity) read from the beliefs.
  std::vector<AccessLog::Access>* reads = nullptr;

 private:
  const Model& m_;
  const State& belief_;
  State& world_;
  int depth_ = 0;
};

// True when `belief` holds another value than `world` for the fact (unknown included).
bool differs(const State& world, const State& belief, AttrId attr, EntityId entity);

// The beliefs every tracked agent starts with: the world, changed by the domain's `beliefs`
// blocks; an agent present in `given` starts with that state instead (a session's beliefs).
std::vector<State> initialBeliefs(const BeliefModel& bm, const State& world,
                                  const std::map<EntityId, const State*>& given = {});

class BeliefTracker : public ActionHook, public Undoable {
 public:
  // `beliefs` holds one state per BeliefModel::agents entry (see initialBeliefs).
  BeliefTracker(std::shared_ptr<const BeliefModel> bm, std::vector<State> beliefs);

  bool beforeApply(const StepView& step, State& world, ActionInsertions* insert) override;
  bool afterApply(const StepView& step, State& world) override;
  bool wantsWrites() const override { return true; }
  // The last block (lastBlock) for the search's failure explanation: the agent, the conjunct
  // of the precondition that fails in its beliefs, and the fact it gets wrong with both values.
  HookBlock explainBlock(const StepView& step, State& world) override;
  void undo(uint64_t token) override;

  const BeliefModel& beliefModel() const { return *bm_; }
  const State& belief(uint32_t agent) const { return beliefs_[agent]; }
  size_t agents() const { return beliefs_.size(); }

  // Why the last beforeApply blocked its action: the agent (index) and a fact it got wrong
  // (attr kNone when the precondition fails in its beliefs on facts it knows).
  struct Block {
    uint32_t agent = kNone;
    AttrId attr = kNone;
    EntityId entity = kNone;
  };
  const Block& lastBlock() const { return lastBlock_; }

  struct Stats {
    uint64_t blocked = 0;    // actions blocked by an agent's beliefs
    uint64_t proposals = 0;  // inform sequences proposed
  };
  const Stats& stats() const { return stats_; }

 private:
  // A fact `listener` must learn before its action.
  struct Need {
    uint32_t listener;
    AttrId attr;
    EntityId entity;
  };

  uint64_t participants(const StepView& step) const;  // tracked participants, as bits
  uint64_t observers(const StepView& step, State& world, uint64_t participants);
  bool predicate(uint32_t fn, Value a, Value b, State& world);
  void learn(uint32_t agent, const State& source, AttrId attr, EntityId entity);
  bool believes(uint32_t agent, const StepView& step, State& world);
  bool findNeeds(uint32_t agent, const StepView& step, State& world);
  void propose(State& world, ActionInsertions& insert);
  bool canSpeak(EntityId speaker, AttrId attr, EntityId entity, const State& world) const;

  const Model& m_;
  std::shared_ptr<const BeliefModel> bm_;
  std::vector<State> beliefs_;
  std::vector<size_t> marks_;  // per undo frame, one trail mark per agent
  std::vector<Value> frame_;
  std::vector<Value> scratch_;
  std::vector<AccessLog::Access> reads_;
  std::vector<Need> needs_;
  std::vector<AttrId> pending_;
  std::vector<std::pair<uint32_t, std::array<Value, 3>>> sequence_;
  uint64_t preObservers_ = 0;
  Block lastBlock_;
  Stats stats_;
};

}  // namespace hatp::beliefs
