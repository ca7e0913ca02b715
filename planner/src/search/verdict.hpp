#pragma once
// What a prune returns: whether it pruned, and what the verdict depends on besides the state
// and the task it was asked about. The failure memory is the only reader of the dependencies:
// it records a failed expansion only when no prune in its subtree relied on something outside
// the subtree (an older expansion on the path, the depth bound, or what comes after the task),
// so that a record stays true wherever the same (state, task, network) comes back.
#include <cstdint>
#include <limits>

namespace hatp::engine {

struct Verdict {
  static constexpr int64_t kNothing = std::numeric_limits<int64_t>::max();
  // Older than every path entry: the depth bound, or an expansion that is not on the path.
  static constexpr int64_t kOutsidePath = -1;

  bool pruned = false;
  // The oldest expansion on the path (its index there) the prune relied on; a
  // depth cut or an expansion off the path: kOutsidePath; kNothing: none.
  int64_t reliesOn = kNothing;
  // It relied on what follows the task (the remaining network): the goal test, a cache hit.
  bool onContinuation = false;

  static Verdict keep() { return {}; }
  // Depends on the state and the task (with its arguments) alone.
  static Verdict prune() { return {true, kNothing, false}; }
  // Relies on the expansion at `entry` of the path (kOutsidePath: older than the path).
  static Verdict pruneRelyingOn(int64_t entry) { return {true, entry, false}; }
  static Verdict depthCut() { return {true, kOutsidePath, false}; }
  static Verdict pruneOnContinuation() { return {true, kNothing, true}; }
};

}  // namespace hatp::engine
