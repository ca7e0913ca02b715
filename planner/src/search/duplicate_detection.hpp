#pragma once
// SearchOptions::duplicateDetection: branch and bound does not expand again a compound task
// whose (state, task, arguments, remaining network) it already expanded at a lower or equal
// cost. Sound: every plan through the repeat is a plan through the first expansion's node at
// no lower cost, and that node's plans were all searched (or are being searched, further up
// the path) with an incumbent no better than today's. The key is the loop check's network
// hash; a hit is confirmed by an exact comparison of the state and of the network (both are
// kept per entry: states once each), so a hash collision never prunes. Entries stop being
// added past the memory cap (the table keeps pruning with what it holds).
#include <cstdint>
#include <span>
#include <unordered_map>
#include <vector>

#include "hatp/state.hpp"
#include "network_hash.hpp"
#include "verdict.hpp"

namespace hatp::engine {

class DuplicateDetection {
 public:
  struct Stats {
    uint64_t prunes = 0;   // SearchStats::duplicatePrunes
    uint64_t entries = 0;  // SearchStats::duplicateEntries
    bool full = false;     // SearchStats::duplicateTableFull: the memory cap was reached
  };

  DuplicateDetection(const State& state, const NetworkHash& hash) : state_(state), hash_(hash) {}
  void prepare(uint64_t memoryBytes);
  bool on() const { return on_; }
  // Compound task `compound` (arguments at `args`), continuation `cont`, network key `key`,
  // about to be expanded at cost `cost`; `judgeKey`: what of the prefix a judge depends on.
  Verdict check(uint64_t key, double cost, uint32_t compound, uint32_t args, uint32_t argc,
                uint32_t cont, std::span<const Value> judgeKey = {});
  const Stats& stats() const { return stats_; }

 private:
  struct Entry {
    double cost;
    uint32_t state;       // index in stateBegin_
    uint32_t network;     // offset in networks_
    uint32_t networkLen;  // values
    uint32_t next;        // the next entry with the same key, kNone: none
  };
  uint32_t storeState();
  size_t bytes() const;
  std::span<const Value> stateAt(uint32_t s) const {
    return {states_.data() + stateBegin_[s], stateBegin_[s + 1] - stateBegin_[s]};
  }

  const State& state_;
  const NetworkHash& hash_;
  bool on_ = false;
  uint64_t cap_ = 0;
  std::unordered_map<uint64_t, uint32_t> byKey_;    // network key -> first entry
  std::unordered_map<uint64_t, uint32_t> byState_;  // fingerprint -> first state
  std::vector<uint32_t> stateNext_;                 // per state: next with its fingerprint
  std::vector<size_t> stateBegin_{0};               // per state: its contents in states_
  std::vector<Value> states_;
  std::vector<Entry> entries_;
  std::vector<Value> networks_;
  std::vector<Value> scratch_;
  Stats stats_;
};

}  // namespace hatp::engine
