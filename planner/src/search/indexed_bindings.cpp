#include "indexed_bindings.hpp"

#include <algorithm>

namespace hatp::engine {

void IndexedBindings::prepare() {
  gens_.resize(m_.methods.size());
  for (size_t mi = 0; mi < m_.methods.size(); ++mi)
    for (const auto& d : m_.methods[mi].decompositions) {
      gens_[mi].emplace_back();
      for (const auto& b : d.bindings) {
        gens_[mi].back().push_back(analyze(b));
        if (gens_[mi].back().back().kind != BindGen::All) ++stats_.indexed;
      }
    }
}

// A conjunct `x >> obj.s` (candidates: the set) or `obj.a == x` (the atom), obj not x.
BindGen IndexedBindings::analyze(const BindingSpec& b) const {
  BindGen g;
  const auto& members = m_.types[b.type].members;
  if (b.condition == kNone || !std::is_sorted(members.begin(), members.end())) return g;
  auto isX = [&](uint32_t e) { return m_.exprs[e].op == Op::Var && m_.exprs[e].a == b.slot; };
  auto fixed = [&](uint32_t e) {
    const ExprNode& n = m_.exprs[e];
    return (n.op == Op::Var && n.a != b.slot) || n.op == Op::Const;
  };
  auto entityTyped = [&](uint32_t e) { return m_.exprs[e].type.kind == BaseKind::Entity; };
  const ExprNode& c = m_.exprs[b.condition];
  uint32_t count = c.op == Op::And ? c.b : 1;
  for (uint32_t i = 0; i < count; ++i) {
    uint32_t e = c.op == Op::And ? m_.lists[c.a + i] : b.condition;
    const ExprNode& n = m_.exprs[e];
    if (n.op == Op::Eq) {
      uint32_t x = n.a, other = n.b;
      if (isX(other)) std::swap(x, other);
      const ExprNode& o = m_.exprs[other];
      if (isX(x) && o.op == Op::AtomGet && fixed(o.a) && entityTyped(x) && entityTyped(other))
        return {BindGen::Atom, static_cast<AttrId>(o.imm), o.a};
    } else if (n.op == Op::SetHas && g.attr2 == kNone && isX(n.a) && fixed(n.b) &&
               m_.attributes[static_cast<AttrId>(n.imm)].valueType.kind == BaseKind::Entity) {
      if (g.kind == BindGen::All) {
        g.kind = BindGen::Set;
        g.attr = static_cast<AttrId>(n.imm);
        g.object = n.b;
      } else {
        g.attr2 = static_cast<AttrId>(n.imm);
        g.object2 = n.b;
      }
    }
  }
  return g;
}

}  // namespace hatp::engine
