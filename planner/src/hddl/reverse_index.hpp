#pragma once
// The reverse index (HddlOptions::reverseIndex): a binary predicate p with a conjunct
// `(p ?x A)` (A bound) in a binding of ?x gets a hidden set attribute `__inv_p` on its second
// argument's type holding the first arguments; the conjunct reads `?x >> A.__inv_p`, so that
// the indexed bindings take ?x's candidates from A's set instead of scanning ?x's type. The
// translator asks `generator` which conjunct of a binding to read so and reports it with
// `use`; after the translation, passes over the actions' effects, the :init facts and the
// attribute declarations keep the index in step with p.
#include <set>
#include <string>
#include <vector>

#include "hatp/ast.hpp"
#include "hatp/hddl.hpp"
#include "hddl/ir.hpp"

namespace hatp::hddl {

class ReverseIndex {
 public:
  explicit ReverseIndex(const Declarations& d) : d_(d) {}

  // The hidden attribute of p's reverse index.
  static std::string attribute(const std::string& pred) { return "__inv_" + pred; }

  // Among the conjuncts bound with ?x (every other variable of theirs is bound before it), the
  // first `(p ?x A)`, A not ?x; null if none. A `(q B ?x)` that gives ?x's candidates from B's
  // set does not stop it: the search then reads the smaller of the two sets (BindGen::attr2),
  // the same candidates in the same order.
  const Cond* generator(const std::vector<const Cond*>& conds, const std::string& x) const;
  // A conjunct on p is read through the index: p gets it.
  void use(const std::string& pred) {
    indexed_.insert(pred);
    ++stats_.conjuncts;
  }

  // After the translation: every add or remove of an indexed p is followed by its mirror.
  void mirrorEffects(ast::EffectList& list);
  // Every :init fact of an indexed p is preceded by its mirror.
  void mirrorFacts(std::vector<ast::FactAssign>& facts);
  // The `__inv_p` attributes, after all others, in the order of the predicates.
  void declareAttributes(std::vector<ast::AttrDecl>& out);
  const HddlReverseIndexStats& stats() const { return stats_; }

 private:
  const Declarations& d_;
  std::set<std::string> indexed_;  // the binary predicates a binding reads through `__inv_p`
  HddlReverseIndexStats stats_;
};

}  // namespace hatp::hddl
