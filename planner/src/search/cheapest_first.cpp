#include "cheapest_first.hpp"

#include <algorithm>
#include <numeric>

namespace hatp::engine {

void CheapestFirst::prepare(const RemainingBound& bound) {
  on_ = true;
  begin_.resize(m_.methods.size());
  order_.clear();
  for (uint32_t k = 0; k < m_.methods.size(); ++k) {
    begin_[k] = static_cast<uint32_t>(order_.size());
    auto n = static_cast<int32_t>(m_.methods[k].decompositions.size());
    auto first = order_.insert(order_.end(), static_cast<size_t>(n), 0);
    std::iota(first, order_.end(), 0);
    std::stable_sort(first, order_.end(),
                     [&](int32_t x, int32_t y) { return bound.body(k, x) < bound.body(k, y); });
    if (!std::is_sorted(first, order_.end())) ++stats_.reordered;
  }
}

}  // namespace hatp::engine
