#pragma once
// SearchOptions::indexedBindings: a SELECT takes its candidates from the set or the atom a
// conjunct of its condition ties the variable to (`x >> o.s`, `o.a == x`) instead of every
// entity of its type. The same candidates in the same order (sets are sorted by entity id, the
// types' member order), so the search is unchanged but for the conditions it does not test.
#include <cstdint>
#include <vector>

#include "hatp/model.hpp"

namespace hatp::engine {

// Where a SELECT takes its candidates from: every entity of the type, or the set or the atom
// one of its condition's conjuncts ties the variable to.
struct BindGen {
  enum Kind : uint8_t { All, Set, Atom } kind = All;
  AttrId attr = kNone;
  uint32_t object = kNone;  // expression
  // Set: a second conjunct `x >> obj2.s2` (e.g. an HDDL reverse index): the smaller set is read.
  AttrId attr2 = kNone;
  uint32_t object2 = kNone;
};

class IndexedBindings {
 public:
  struct Stats {
    uint32_t indexed = 0;  // bindings whose candidates come from a set or an atom
  };

  explicit IndexedBindings(const Model& model) : m_(model) {}
  void prepare();
  // The candidates' source of binding k of decomposition `decomp` of `method` (All when off).
  const BindGen& generator(uint32_t method, int32_t decomp, uint32_t k) const {
    if (gens_.empty()) return all_;
    return gens_[method][static_cast<size_t>(decomp)][k];
  }
  const Stats& stats() const { return stats_; }

 private:
  BindGen analyze(const BindingSpec& b) const;

  const Model& m_;
  std::vector<std::vector<std::vector<BindGen>>> gens_;  // method, decomposition, binding
  BindGen all_;
  Stats stats_;
};

}  // namespace hatp::engine
