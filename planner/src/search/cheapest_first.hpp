#pragma once
// SearchOptions::cheapestFirst: a method's decompositions are tried in the order of their
// remaining-cost bound (RemainingBound::body; ties keep the file order), so that the first
// plan is already a cheap one and branch and bound starts with a tight incumbent. The order
// of the methods is kept: a method's goal is tested when the search reaches that method, and
// an achieved goal ends the task, so moving methods would change the plans searched; inside a
// method the goal is tested once, before any decomposition, so this order changes nothing but
// the order in which the same plans are met.
#include <cstdint>
#include <vector>

#include "hatp/model.hpp"
#include "remaining_bound.hpp"

namespace hatp::engine {

class CheapestFirst {
 public:
  struct Stats {
    uint32_t reordered = 0;  // SearchStats::methodsReordered: methods whose order changed
  };

  explicit CheapestFirst(const Model& model) : m_(model) {}
  void prepare(const RemainingBound& bound);
  bool on() const { return on_; }
  // The decomposition to try at position `pos` of method `methodId`.
  int32_t at(uint32_t methodId, int32_t pos) const {
    return order_[begin_[methodId] + static_cast<uint32_t>(pos)];
  }
  const Stats& stats() const { return stats_; }

 private:
  const Model& m_;
  bool on_ = false;
  std::vector<uint32_t> begin_;  // method -> its first entry in order_
  std::vector<int32_t> order_;
  Stats stats_;
};

}  // namespace hatp::engine
