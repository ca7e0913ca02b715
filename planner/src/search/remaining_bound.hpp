#pragma once
// SearchOptions::remainingCostBound: an admissible lower bound on the cost of the remaining
// task network, so that branch and bound cuts a branch when cost so far + (judge's penalty
// bound) + the bound of every task still to do reaches the best plan's cost.
//
// Per task symbol (lifted: the arguments are not looked at), computed once per model to the
// least fixpoint: an action costs at least the lower bound of its cost expression (interval
// arithmetic with every argument and attribute unknown; 0 when nothing better is known, as
// costs are checked non-negative); a compound task at least the least, over its methods, of 0
// when the method has a goal (it may hold when the task starts) or else the least over the
// decompositions of the sum of their subtasks' bounds. A task with no finite decomposition
// tree gets +infinity. The state refines it where the engine already knows more: a body
// pushed after its method's goal was tested false and its precondition held counts its own
// subtasks, not its task's 0. Admissible: every real plan of a task is a derivation tree the
// fixpoint ranges over, with actions that cost at least their bound; actions a hook inserts,
// social-rule penalties (non-negative) and costs computed by C++ functions only add to it.
#include <cstdint>
#include <limits>
#include <vector>

#include "hatp/model.hpp"
#include "stacks.hpp"
#include "verdict.hpp"

namespace hatp::engine {

class RemainingBound {
 public:
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  struct Stats {
    uint64_t prunes = 0;  // SearchStats::boundPrunes
  };

  RemainingBound(const Model& model, const Goal& goal, const std::vector<Agenda>& agenda)
      : m_(model), goal_(goal), agenda_(agenda) {}

  // Computes the tables (once per search; a fixpoint over the model's tasks). `prune`: cut
  // branches with it; otherwise the tables only serve lowerBound() when the search stops.
  void prepare(bool prune);
  bool on() const { return on_; }
  bool ready() const { return ready_; }

  double action(uint32_t id) const { return actionBound_[id]; }
  double compound(uint32_t id) const { return taskBound_[id]; }
  double task(bool primitive, uint32_t id) const {
    return primitive ? actionBound_[id] : taskBound_[id];
  }
  // The bound of decomposition `di` of method `methodId` (its subtasks' sum).
  double body(uint32_t methodId, int32_t di) const {
    return bodyBound_[bodyBegin_[methodId] + static_cast<uint32_t>(di)];
  }
  // The bound of the remaining network from agenda entry i (kNone: nothing left). Memoised per
  // entry (entries are immutable), cut back with the agenda.
  double network(uint32_t i) {
    if (i == kNone) return 0;
    if (known_ < agenda_.size()) forgetNew();
    return memo_[i] >= 0 ? memo_[i] : networkFrom(i);
  }
  // A prune: cost so far + `extra` (what is about to be added) + the network's bound reaches
  // `best`. It depends on the cost so far and what follows: a continuation verdict.
  Verdict check(double costSoFar, double extra, uint32_t cont, double best) {
    if (costSoFar + extra + network(cont) < best) return Verdict::keep();
    ++stats_.prunes;
    return Verdict::pruneOnContinuation();
  }
  // The agenda was cut back to `size` entries.
  void truncate(size_t size) {
    if (known_ > size) known_ = size;
  }
  const Stats& stats() const { return stats_; }

  // The lower bound of a cost expression over every argument and state, by intervals: for
  // docs and tests. kNone: the default cost 1.
  double costLowerBound(uint32_t expr) const;

 private:
  struct Interval {
    double lo, hi;
  };
  Interval interval(uint32_t expr, int depth) const;
  double networkFrom(uint32_t i);
  void forgetNew() {
    if (memo_.size() < agenda_.size()) memo_.resize(std::max(agenda_.size(), 2 * memo_.size()));
    std::fill(memo_.begin() + static_cast<std::ptrdiff_t>(known_),
              memo_.begin() + static_cast<std::ptrdiff_t>(agenda_.size()), -1.0);
    known_ = agenda_.size();
  }

  const Model& m_;
  const Goal& goal_;
  const std::vector<Agenda>& agenda_;
  bool on_ = false, ready_ = false;
  std::vector<double> actionBound_, taskBound_;
  std::vector<uint32_t> bodyBegin_;  // method -> its first decomposition in bodyBound_
  std::vector<double> bodyBound_;
  std::vector<double> rootSuffix_;  // goal tasks from k on -> the sum of their bounds
  std::vector<double> memo_;        // per agenda entry, -1: not yet
  size_t known_ = 0;
  std::vector<uint32_t> chain_;
  Stats stats_;
};

}  // namespace hatp::engine
