#pragma once
// The pullup (HddlOptions::pullup): a totally ordered method also checks the literals its
// subtasks need when they start and that no earlier subtask may change (an action's
// precondition literals, a compound task's entry conditions), so that its free variables are
// bound against the state when the method is tried. A pass over the pending methods: prepare
// computes what each compound task may write and its entry conditions, then conditions gives
// each method's conditions.
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "hatp/hddl.hpp"
#include "hddl/ir.hpp"

namespace hatp::hddl {

class Pullup {
 public:
  explicit Pullup(const Declarations& d) : d_(d) {}

  // Before any method is translated: the tasks' writes and entry conditions, to fixpoints.
  void prepare(const std::vector<PendingMethod>& methods);
  // `own` with the literals of the subtasks `calls` pulled up (variables typed by `scope`).
  std::vector<Cond> conditions(const std::vector<ast::TaskCall>& calls,
                               const std::vector<Cond>& own, const Scope& scope);
  const HddlPullupStats& stats() const { return stats_; }

 private:
  std::vector<Cond> pulledConditions(const std::vector<ast::TaskCall>& calls,
                                     const std::vector<Cond>& own, const Scope& scope) const;
  std::vector<Cond> subtaskNeeds(const ast::TaskCall& call) const;
  bool simpleLiteral(const SExprs& s, uint32_t n, std::string& pred) const;
  const std::vector<WritePattern>* writesOf(const std::string& name) const;
  std::vector<std::string> literalTypes(const Cond& c, const Scope& scope) const;
  bool fitsPredicate(const std::vector<std::string>& types, const PredRec& p) const;
  bool mayWrite(const std::vector<WritePattern>& written, const std::string& pred,
                const std::vector<std::string>& types) const;
  void computeTaskWrites(const std::vector<PendingMethod>& methods);
  std::optional<Cond> asEntryCondition(const Cond& c,
                                       const std::vector<std::string>& headVars) const;
  void computeEntryConditions(const std::vector<PendingMethod>& methods);

  // Entry conditions name the task's parameters `?__p0`, `?__p1`... ("__" names are reserved).
  static constexpr size_t kNoParam = static_cast<size_t>(-1);
  static std::string taskParamName(size_t i) { return "?__p" + std::to_string(i); }
  static size_t taskParamIndex(std::string_view name);

  const Declarations& d_;
  // Per compound task: what any of its decompositions may write, and its entry conditions.
  std::unordered_map<std::string, std::vector<WritePattern>> taskWrites_;
  std::unordered_map<std::string, std::vector<Cond>> entryConditions_;
  HddlPullupStats stats_;
};

}  // namespace hatp::hddl
