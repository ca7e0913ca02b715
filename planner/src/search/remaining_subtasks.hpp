#pragma once
// The subtasks of a body not started yet, in execution order: the one walk that the network
// hash, the goal test and the deferred bindings share.
#include <bit>
#include <cstdint>
#include <type_traits>

#include "hatp/model.hpp"

namespace hatp::engine {

enum class SubtaskOrder : uint8_t {
  Execution,  // a totally ordered body's subtasks each after its predecessors
  Any,        // index order: for callers that take a union (skips the quadratic order walk)
};

// Calls visit(i) for the index i of each subtask of `body` not in `done`: a sequential body's
// from the count `done` on; a totally ordered body's in execution order (SubtaskOrder::
// Execution) or index order (Any); a partial order's in index order, which is one order among
// those the search may choose (callers that need the search's order test totallyOrdered).
// When visit returns bool, false stops the walk; the result is false when it was stopped.
template <class Visit>
bool forEachRemainingSubtask(const DecompositionSchema& body, uint64_t done, SubtaskOrder order,
                             Visit&& visit) {
  auto call = [&](uint32_t i) {
    if constexpr (std::is_same_v<decltype(visit(i)), bool>) {
      return visit(i);
    } else {
      visit(i);
      return true;
    }
  };
  if (body.sequential) {
    for (size_t i = done; i < body.tasks.size(); ++i)
      if (!call(static_cast<uint32_t>(i))) return false;
    return true;
  }
  uint64_t open = body.allTasks & ~done;
  if (order == SubtaskOrder::Any || !body.totallyOrdered) {
    for (; open; open &= open - 1)
      if (!call(static_cast<uint32_t>(std::countr_zero(open)))) return false;
    return true;
  }
  while (open) {
    // The first open subtask whose predecessors are done (an acyclic order has one).
    uint32_t i = 0;
    for (uint64_t o = open; o; o &= o - 1) {
      i = static_cast<uint32_t>(std::countr_zero(o));
      if ((body.tasks[i].predecessors & ~done) == 0) break;
    }
    done |= uint64_t(1) << i;
    open &= ~(uint64_t(1) << i);
    if (!call(i)) return false;
  }
  return true;
}

}  // namespace hatp::engine
