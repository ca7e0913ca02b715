#pragma once
// SearchTechniques::explainFailures: where the search failed deepest. The engine reports each
// failure (a method's precondition, an empty binding, an action's precondition, a hook's
// block, a rule, the cost bound); one compare decides whether it is deeper than every earlier
// one, by the actions the partial plan holds and then its tree nodes (the partial plan that
// came closest to a plan). Only then are its ids and the few values it needs copied (the task's
// arguments, the method's variables, up to 8 enclosing tasks): that happens at most once per
// new depth, not per node. The text (names, the condition as written, file:line:column) is
// made once, after the search, by explain().
#include <cstdint>
#include <optional>
#include <vector>

#include "hatp/eval.hpp"
#include "hatp/search.hpp"
#include "stacks.hpp"

namespace hatp::engine {

class FailureExplainer {
 public:
  struct Stats {
    uint64_t records = 0;  // SearchStats::failureRecords
  };
  enum class Kind : uint8_t {
    MethodPrecondition,
    Binding,
    ActionPrecondition,
    Blocked,
    SocialRule,
    CostBound
  };

  FailureExplainer(const Model& model, const std::vector<TreeRec>& tree,
                   const std::vector<Value>& values)
      : m_(model), tree_(tree), values_(values) {}

  void prepare() { on_ = true; }
  bool on() const { return on_; }

  // The hot-path test: is a failure with this partial plan deeper than the deepest so far?
  bool deeper(size_t steps, size_t treeNodes) const {
    return on_ && ((uint64_t(steps) << 32) | uint64_t(treeNodes)) >= deeper_;
  }
  // The same for a method's precondition, which also records the task's other decompositions
  // that fail at the deepest point (as deep: the key equals the deepest's).
  bool asDeep(size_t steps, size_t treeNodes) const {
    return on_ && ((uint64_t(steps) << 32) | uint64_t(treeNodes)) + 1 >= deeper_;
  }

  // The recorders, called only when deeper() said so. `eval` re-evaluates the precondition's
  // conjuncts in the same frame to find the one that fails (no allocation).
  void methodPrecondition(uint32_t task, uint32_t args, uint32_t argc, uint32_t method,
                          int32_t decomposition, Value* frame, uint32_t parentTree, Evaluator& eval,
                          size_t steps);
  void binding(uint32_t method, int32_t decomposition, uint32_t binding, const Value* frame,
               uint32_t tree, size_t steps);
  void actionPrecondition(uint32_t action, Value* frame, uint32_t parentTree, Evaluator& eval,
                          size_t steps);
  void blocked(uint32_t action, const Value* args, uint32_t parentTree, const HookBlock& why,
               size_t steps);
  void socialRule(uint32_t action, const Value* args, uint32_t parentTree, const std::string* rule,
                  size_t steps);
  void costBound(uint32_t action, const Value* args, uint32_t parentTree, double bound,
                 size_t steps);

  // The deepest failure as text; nullopt when none was recorded.
  std::optional<FailureExplanation> explain() const;
  const Stats& stats() const { return stats_; }

 private:
  static constexpr size_t kMaxAlsoFailed = 8;
  struct OtherDecomposition {
    uint32_t method;
    int32_t decomposition;
    uint32_t condition;
  };

  // An enclosing task: a tree node's compound task, method and arguments (in taskArgs_).
  struct Enclosing {
    uint32_t task, method, argsBegin, argc;
    int32_t decomposition;
  };

  void begin(Kind kind, size_t steps);
  void copyAction(uint32_t action, const Value* args, uint32_t parentTree);
  void copyEnclosing(uint32_t tree);
  uint32_t failingConjunct(uint32_t expr, Value* frame, Evaluator& eval) const;
  std::string taskText(uint32_t task, uint32_t method, const Value* args, uint32_t argc) const;
  std::string actionText() const;
  std::string message(const FailureExplanation& e) const;

  const Model& m_;
  const std::vector<TreeRec>& tree_;
  const std::vector<Value>& values_;
  bool on_ = false;
  uint64_t deeper_ = 0;  // one more than (steps << 32) | tree nodes of the deepest failure
  bool have_ = false;

  // The deepest failure, in ids.
  Kind kind_ = Kind::MethodPrecondition;
  uint32_t steps_ = 0, treeNodes_ = 0;
  uint32_t method_ = kNone, binding_ = kNone, action_ = kNone, condition_ = kNone;
  int32_t decomposition_ = -1;
  double bound_ = 0;
  HookBlock block_;
  const std::string* rule_ = nullptr;  // the judge's, alive until explain()
  std::vector<Value> frame_;           // the method's frame (method kinds) or the action's args
  std::vector<Enclosing> within_;      // [0]: the task being decomposed or the action's parent
  std::vector<OtherDecomposition> alsoFailed_;
  std::vector<Value> taskArgs_;
  Stats stats_;
};

}  // namespace hatp::engine
