#include "duplicate_detection.hpp"

#include <algorithm>

namespace hatp::engine {

void DuplicateDetection::prepare(uint64_t memoryBytes) {
  on_ = memoryBytes > 0;
  cap_ = memoryBytes;
  byKey_.reserve(1024);
  byState_.reserve(1024);
}

// Rough: the arenas, the entries and the hash maps' nodes (about 32 bytes each).
size_t DuplicateDetection::bytes() const {
  return states_.capacity() * sizeof(Value) + networks_.capacity() * sizeof(Value) +
         entries_.capacity() * sizeof(Entry) + stateBegin_.capacity() * sizeof(size_t) +
         stateNext_.capacity() * sizeof(uint32_t) + (byKey_.size() + byState_.size()) * 32;
}

// The current state's index among the stored ones, stored now if it is new.
uint32_t DuplicateDetection::storeState() {
  uint64_t fp = state_.fingerprint();
  auto [it, fresh] = byState_.try_emplace(fp, kNone);
  for (uint32_t s = it->second; s != kNone; s = stateNext_[s])
    if (state_.sameContents(stateAt(s))) return s;
  auto s = static_cast<uint32_t>(stateNext_.size());
  stateNext_.push_back(it->second);
  it->second = s;
  state_.appendContents(states_);
  stateBegin_.push_back(states_.size());
  (void)fresh;
  return s;
}

Verdict DuplicateDetection::check(uint64_t key, double cost, uint32_t compound, uint32_t args,
                                  uint32_t argc, uint32_t cont, std::span<const Value> judgeKey) {
  scratch_.clear();
  hash_.appendNetwork(compound, args, argc, cont, scratch_);
  scratch_.insert(scratch_.end(), judgeKey.begin(), judgeKey.end());
  auto found = byKey_.find(key);
  uint32_t head = found == byKey_.end() ? kNone : found->second;
  for (uint32_t k = head; k != kNone; k = entries_[k].next) {
    Entry& e = entries_[k];
    if (e.networkLen != scratch_.size() ||
        !std::equal(scratch_.begin(), scratch_.end(), networks_.begin() + e.network) ||
        !state_.sameContents(stateAt(e.state)))
      continue;  // a hash collision
    if (e.cost <= cost) {
      ++stats_.prunes;
      return Verdict::pruneOnContinuation();
    }
    e.cost = cost;  // cheaper this time: expanded again, and the bar is lowered
    return Verdict::keep();
  }
  if (stats_.full || bytes() >= cap_) {
    stats_.full = true;
    return Verdict::keep();
  }
  auto index = static_cast<uint32_t>(entries_.size());
  entries_.push_back({cost, storeState(), static_cast<uint32_t>(networks_.size()),
                      static_cast<uint32_t>(scratch_.size()), head});
  networks_.insert(networks_.end(), scratch_.begin(), scratch_.end());
  byKey_[key] = index;
  ++stats_.entries;
  return Verdict::keep();
}

}  // namespace hatp::engine
