#include "failure_memory.hpp"

#include <algorithm>
#include <bit>

namespace hatp::engine {

void FailureMemory::prepare(uint32_t entries, bool failedTasks) {
  on_ = true;
  // Starts small and doubles while it fills, up to the size asked for: small problems do not
  // pay for clearing a large table.
  failuresMax_ = std::bit_ceil(std::clamp<uint32_t>(entries, 2, 1u << 30));
  failures_.assign(std::min<size_t>(failuresMax_, 4096), 0);
  failedTasks_ = failedTasks;
  tainted_ = failedTasks;
  entries_.reserve(128);
}

void FailureMemory::startSoundRun() {
  std::fill(failures_.begin(), failures_.end(), 0);
  failureCount_ = 0;
  tainted_ = false;
}

}  // namespace hatp::engine
