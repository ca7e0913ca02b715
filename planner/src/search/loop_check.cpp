#include "loop_check.hpp"

#include <algorithm>

namespace hatp::engine {

void LoopCheck::clear() {
  keys_.clear();
  slots_.clear();
  std::fill(table_.begin(), table_.end(), kNone);
}

}  // namespace hatp::engine
