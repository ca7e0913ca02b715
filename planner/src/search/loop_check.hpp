#pragma once
// SearchOptions::loopCheck: prunes a compound task whose (state, task, arguments, remaining
// network) repeats an expansion on the current path. Sound: the repeat's plans are no cheaper
// than the first's (costs are non-negative), and the first one's are still to be explored.
// It relies on the repeated expansion, so its verdict names that path entry.
#include <algorithm>
#include <cstdint>
#include <vector>

#include "hatp/model.hpp"
#include "verdict.hpp"

namespace hatp::engine {

class LoopCheck {
 public:
  struct Stats {
    uint64_t prunes = 0;  // SearchStats::loopPrunes
  };

  void prepare() {
    on_ = true;
    table_.assign(256, kNone);
    keys_.reserve(128);
    slots_.reserve(128);
  }
  bool on() const { return on_; }
  // The expansion about to be pushed as path entry `keys_.size()`, with its network key.
  Verdict check(uint64_t key) {
    uint32_t j = find(key);
    if (j == kNone) return Verdict::keep();
    ++stats_.prunes;
    return Verdict::pruneRelyingOn(j);
  }
  void push(uint64_t key);
  void pop() {
    table_[slots_.back()] = kNone;
    keys_.pop_back();
    slots_.pop_back();
  }
  void clear();
  const Stats& stats() const { return stats_; }

 private:
  uint32_t find(uint64_t key) const {
    const size_t mask = table_.size() - 1;
    for (size_t i = key & mask;; i = (i + 1) & mask) {
      uint32_t p = table_[i];
      if (p == kNone) return kNone;
      if (keys_[p] == key) return p;
    }
  }
  void place(uint32_t index);

  bool on_ = false;
  std::vector<uint64_t> keys_;   // per path entry: its network key
  std::vector<uint32_t> slots_;  // per path entry: its slot in table_
  std::vector<uint32_t> table_;  // open addressing over path indices, kNone: empty
  Stats stats_;
};

inline void LoopCheck::place(uint32_t index) {
  const size_t mask = table_.size() - 1;
  size_t i = keys_[index] & mask;
  while (table_[i] != kNone) i = (i + 1) & mask;
  table_[i] = index;
  slots_[index] = static_cast<uint32_t>(i);
}

// Linear probing with deletions in reverse insertion order needs no tombstones: the entry
// removed is always the last one placed.
inline void LoopCheck::push(uint64_t key) {
  auto index = static_cast<uint32_t>(keys_.size());
  keys_.push_back(key);
  slots_.push_back(0);
  if (keys_.size() * 2 > table_.size()) {
    table_.assign(table_.size() * 2, kNone);
    for (uint32_t k = 0; k < keys_.size(); ++k) place(k);
  } else {
    place(index);
  }
}

inline void LoopCheck::clear() {
  keys_.clear();
  slots_.clear();
  std::fill(table_.begin(), table_.end(), kNone);
}

}  // namespace hatp::engine
