#pragma once
// SearchOptions::pruneRepeatedAncestors: prunes a compound task that an ancestor (one of the
// nearest 256) decomposed with the same arguments in the same state (left recursion:
// get_to(v, l) -> get_to(v, l2) drive(l2, l), with actions that undo each other in between).
// Ends such infinite descents, but may miss plans that need the nesting: its verdict relies on
// the ancestor's expansion.
#include <algorithm>
#include <cstdint>
#include <vector>

#include "hatp/model.hpp"
#include "stacks.hpp"
#include "verdict.hpp"

namespace hatp::engine {

class AncestorPrune {
 public:
  struct Stats {
    uint64_t prunes = 0;  // SearchStats::ancestorPrunes
  };

  AncestorPrune(const std::vector<TreeRec>& tree, const std::vector<Value>& values)
      : tree_(tree), values_(values) {}
  void prepare() {
    on_ = true;
    links_.reserve(256);
    origins_.reserve(256);
  }
  bool on() const { return on_; }
  // The tree node just added; a decomposition's expansion is entry `path` of the path (kNone:
  // none), made in the state of fingerprint `state`.
  void onTreeNode(const TreeRec& r, uint32_t path, uint64_t state) {
    links_.push_back({r.parent, r.primitive ? 0u : key(r.task, r.args, r.argc, state)});
    origins_.push_back({state, path});
  }
  // The tree was cut back to `size` nodes.
  void truncate(size_t size) {
    links_.resize(size);
    origins_.resize(size);
  }
  // Task `compound` (arguments at `args` in values) about to be expanded under tree node
  // `parent` in the state of fingerprint `now`.
  Verdict check(uint32_t compound, uint32_t args, uint32_t argc, uint32_t node, uint64_t now) {
    constexpr int kAncestorWalk = 256;
    const uint32_t k = key(compound, args, argc, now);
    for (int n = 0; node != kNone && n < kAncestorWalk; node = links_[node].parent, ++n) {
      if (links_[node].key != k) continue;
      const TreeRec& r = tree_[node];
      if (origins_[node].state != now || r.primitive || r.task != compound || r.argc != argc)
        continue;
      if (!std::equal(values_.begin() + r.args, values_.begin() + r.args + argc,
                      values_.begin() + args))
        continue;
      ++stats_.prunes;
      uint32_t path = origins_[node].path;
      return Verdict::pruneRelyingOn(path == kNone ? Verdict::kOutsidePath
                                                   : static_cast<int64_t>(path));
    }
    return Verdict::keep();
  }
  const Stats& stats() const { return stats_; }

 private:
  // Never 0 (the key of primitive nodes, which are never ancestors).
  uint32_t key(uint32_t compound, uint32_t args, uint32_t argc, uint64_t state) const {
    uint64_t h = combine(state, compound);
    for (uint32_t k = 0; k < argc; ++k) h = combine(h, static_cast<uint64_t>(values_[args + k]));
    return static_cast<uint32_t>(h >> 32) | 1;
  }

  // The walk reads links_ (8 bytes per node) and compares a 32-bit key of (task, arguments,
  // state) before the tree's records themselves.
  struct Link {
    uint32_t parent, key;
  };
  struct Origin {
    uint64_t state;
    uint32_t path;
  };
  const std::vector<TreeRec>& tree_;
  const std::vector<Value>& values_;
  bool on_ = false;
  std::vector<Link> links_;      // per tree node
  std::vector<Origin> origins_;  // per tree node
  Stats stats_;
};

}  // namespace hatp::engine
