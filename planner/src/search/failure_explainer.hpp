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
#include <limits>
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

  void prepare() {
    on_ = true;
    deeper_ = 0;
  }
  bool on() const { return on_; }

  // A partial plan's depth as one number: its steps, then its tree nodes, from the sizes of the
  // engine's stacks in bytes (the same order as the counts, without a division).
  static uint64_t depthKey(size_t stepBytes, size_t treeBytes) {
    return (uint64_t(stepBytes) << 32) | uint64_t(treeBytes);
  }
  static uint64_t depthKeyOf(size_t steps, size_t treeNodes) {
    return depthKey(steps * sizeof(StepRec), treeNodes * sizeof(TreeRec));
  }
  // The hot-path test: is a failure at this depth deeper than the deepest so far? (Never when
  // off: deeper_ is then the largest key.)
  bool deeper(uint64_t key) const { return __builtin_expect(key >= deeper_, 0); }
  // The same for a method's precondition, which also records the task's other decompositions
  // that fail at the deepest point (as deep: the key equals the deepest's).
  bool asDeep(uint64_t key) const { return __builtin_expect(key + 1 >= deeper_, 0); }

  // The recorders, called only when deeper() said so (cold: out of the engine's hot code).
  // `eval` re-evaluates the precondition's conjuncts in the same frame to find the one that
  // fails (no allocation).
  [[gnu::cold]] void methodPrecondition(uint32_t task, uint32_t args, uint32_t argc,
                                        uint32_t method, int32_t decomposition, Value* frame,
                                        uint32_t parentTree, Evaluator& eval, size_t steps);
  [[gnu::cold]] void binding(uint32_t method, int32_t decomposition, uint32_t binding,
                             const Value* frame, uint32_t tree, size_t steps);
  [[gnu::cold]] void actionPrecondition(uint32_t action, Value* frame, uint32_t parentTree,
                                        Evaluator& eval, size_t steps);
  [[gnu::cold]] void blocked(uint32_t action, const Value* args, uint32_t parentTree,
                             const HookBlock& why, size_t steps);
  [[gnu::cold]] void socialRule(uint32_t action, const Value* args, uint32_t parentTree,
                                const std::string* rule, size_t steps);
  [[gnu::cold]] void costBound(uint32_t action, const Value* args, uint32_t parentTree,
                               double bound, size_t steps);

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
  // One more than the deepest failure's depthKey; the largest key while off.
  uint64_t deeper_ = std::numeric_limits<uint64_t>::max();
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
