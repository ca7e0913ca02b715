#pragma once
// The records the engine's stacks hold and the techniques read: agenda entries, tree nodes and
// plan steps; and the hash mixing the network keys share.
#include <cstdint>

#include "hatp/model.hpp"

namespace hatp::engine {

// The remaining work: an immutable linked list (through `next`) of partly done bodies.
struct Agenda {
  const DecompositionSchema* body;  // null: the root goal
  uint64_t done;                    // subtasks started (root: index of the next goal task)
  uint32_t env;                     // frame offset in values
  uint32_t tree;                    // tree node of the task this body decomposes
  uint32_t depth;
  uint32_t next;            // continuation, kNone at the root
  uint32_t method = kNone;  // the body's method (network hashing)
};
// The techniques' memos per entry are in arrays of their own (NetworkHash, GoalReachability).
static_assert(sizeof(Agenda) == 40);

struct TreeRec {
  uint32_t parent;
  bool primitive;
  uint32_t task;
  uint32_t args, argc;  // in values
  uint32_t method;
  int32_t decomposition;
  uint32_t env, envSize;
  uint32_t step;
};

struct StepRec {
  uint32_t action;
  uint32_t args, argc;
  uint32_t serial;  // a count of the steps applied (GoalReachability::overflowReachable)
  double cost, duration;
  uint32_t tree;
  uint32_t alternative;
  uint32_t attachBegin;
  bool inserted;
};

inline uint64_t mix(uint64_t x) {
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}
inline uint64_t combine(uint64_t h, uint64_t v) {
  return mix(h ^ (v + 0x9e3779b97f4a7c15ull + (h << 6)));
}

}  // namespace hatp::engine
