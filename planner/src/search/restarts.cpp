#include "restarts.hpp"

#include <algorithm>

namespace hatp::engine {

uint32_t Restarts::beginRound(uint32_t round, uint64_t nodes) {
  uint32_t cap = depthLimit_;
  if (round % 2 == 1 && round / 2 < 28) cap = std::min(depthLimit_, 8u << (round / 2));
  roundEnd_ = nodes + (uint64_t(roundNodes_) << std::min(round, 40u));
  capCut_ = budgetHit_ = false;
  return cap;
}

bool Restarts::nextRound(bool stopped) {
  if (!budgetHit_ && !capCut_) return false;  // a plan, a limit, or nothing left to explore
  if (stopped && !budgetHit_) return false;
  ++stats_.restarts;
  return true;
}

}  // namespace hatp::engine
