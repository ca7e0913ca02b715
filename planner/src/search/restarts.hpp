#pragma once
// SearchOptions::restartNodes (mode First): the search runs in rounds. Round r has a budget of
// restartNodes * 2^r nodes; odd rounds also cap the nesting at 8 * 2^(r / 2) (iterative
// deepening: short recursions first). A round that ends without a cut (a plan, an exhausted
// space) or on a real limit ends the search; the failure memory is kept between rounds.
#include <cstdint>
#include <limits>

namespace hatp::engine {

class Restarts {
 public:
  struct Stats {
    uint64_t restarts = 0;  // SearchStats::restarts: rounds ended by their cut
  };

  void prepare(uint32_t roundNodes, uint32_t depthLimit) {
    on_ = true;
    roundNodes_ = roundNodes;
    depthLimit_ = depthLimit;
  }
  bool on() const { return on_; }
  // Starts round `round` after `nodes` nodes; returns its nesting cap.
  uint32_t beginRound(uint32_t round, uint64_t nodes);
  // The node count reached the round's budget (never when off).
  bool budgetReached(uint64_t nodes) {
    if (nodes < roundEnd_) return false;
    budgetHit_ = true;
    return true;
  }
  // A task was cut by the round's nesting cap (not by SearchOptions::depthLimit).
  void onCapCut() { capCut_ = true; }
  // After a round: whether another one runs (`stopped`: the search stopped on a limit).
  bool nextRound(bool stopped);
  const Stats& stats() const { return stats_; }

 private:
  bool on_ = false, capCut_ = false, budgetHit_ = false;
  uint32_t roundNodes_ = 0, depthLimit_ = 0;
  uint64_t roundEnd_ = std::numeric_limits<uint64_t>::max();
  Stats stats_;
};

}  // namespace hatp::engine
