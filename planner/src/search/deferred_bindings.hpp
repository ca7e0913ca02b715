#pragma once
// SearchOptions::deferBindings: a SELECT without condition (any entity of its type) in a totally
// ordered body whose subtasks take plain variables and constants is bound just before the first
// subtask that uses its variable, when no other binding's condition or key mentions it. The
// candidates are the same wherever it is bound, and the subtasks before it are not redone for
// each one. The engine binds them (ChoiceKind::LateBind); this class decides which and where.
#include <cstdint>
#include <vector>

#include "hatp/model.hpp"
#include "stacks.hpp"

namespace hatp::engine {

// Per decomposition: the bindings bound just before a subtask instead of at the decomposition.
struct LateBindings {
  std::vector<char> deferred;                 // per binding
  std::vector<std::vector<uint32_t>> before;  // per subtask: bindings to bind first
};

class DeferredBindings {
 public:
  struct Stats {
    uint32_t deferred = 0;  // bindings moved before a subtask
  };

  explicit DeferredBindings(const Model& model) : m_(model) {}
  void prepare();
  bool on() const { return !late_.empty(); }
  // Decomposition `di` of `method`'s deferred bindings; null when off.
  const LateBindings* of(uint32_t method, int32_t di) const {
    return late_.empty() ? nullptr : &late_[method][static_cast<size_t>(di)];
  }
  // The deferred bindings of an agenda entry's body (none for the root); only when on().
  const LateBindings& of(const Agenda& a) const {
    if (a.method == kNone) return none_;
    auto di = static_cast<size_t>(a.body - m_.methods[a.method].decompositions.data());
    return late_[a.method][di];
  }
  const Stats& stats() const { return stats_; }

 private:
  void analyze(const DecompositionSchema& d, LateBindings& out) const;
  void collectVars(uint32_t e, std::vector<uint32_t>& out, int depth) const;

  const Model& m_;
  std::vector<std::vector<LateBindings>> late_;  // method, decomposition
  LateBindings none_;
  Stats stats_;
};

}  // namespace hatp::engine
