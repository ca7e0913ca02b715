// The reverse-index pass (reverse_index.hpp).
#include "hddl/reverse_index.hpp"

#include "hddl/syntax.hpp"

namespace hatp::hddl {

const Cond* ReverseIndex::generator(const std::vector<const Cond*>& conds,
                                    const std::string& x) const {
  for (const Cond* c : conds) {
    std::string_view a, b;
    if (d_.binaryAtom(*c, a, b) && a == x && b != x) return c;
  }
  return nullptr;
}

// The effects on a reverse-indexed predicate p get their mirror on `__inv_p` right after them,
// in the same list (deletes stay before adds, inside the same forall or when).
void ReverseIndex::mirrorEffects(ast::EffectList& list) {
  if (indexed_.empty()) return;
  ast::EffectList out;
  out.reserve(list.size());
  for (auto& e : list) {
    mirrorEffects(e.thenEffects);
    mirrorEffects(e.elseEffects);
    bool mirror = (e.kind == ast::Effect::Kind::Add || e.kind == ast::Effect::Kind::Remove) &&
                  e.target && e.target->kind == ast::Expr::Kind::Attr &&
                  indexed_.count(e.target->text) && e.target->args.size() == 1 &&
                  e.target->args[0]->kind == ast::Expr::Kind::Name && e.value &&
                  e.value->kind == ast::Expr::Kind::Name;
    ast::Effect m;
    if (mirror) {
      m.kind = e.kind;
      m.loc = e.loc;
      m.target =
          attrExpr(nameExpr(e.value->text, e.value->loc), attribute(e.target->text), e.target->loc);
      m.value = nameExpr(e.target->args[0]->text, e.target->args[0]->loc);
    }
    out.push_back(std::move(e));
    if (mirror) {
      out.push_back(std::move(m));
      ++stats_.mirrorEffects;
    }
  }
  list = std::move(out);
}

void ReverseIndex::mirrorFacts(std::vector<ast::FactAssign>& facts) {
  if (indexed_.empty()) return;
  std::vector<ast::FactAssign> out;
  out.reserve(facts.size());
  for (auto& fact : facts) {
    // A fact of a binary predicate adds its second argument's name to its first's set.
    if (fact.add && indexed_.count(fact.attr) && fact.value &&
        fact.value->kind == ast::Expr::Kind::Name) {
      ast::FactAssign mirror;
      mirror.loc = fact.loc;
      mirror.attr = attribute(fact.attr);
      mirror.entity = fact.value->text;
      mirror.add = true;
      mirror.value = nameExpr(fact.entity, fact.loc);
      out.push_back(std::move(mirror));
      ++stats_.mirrorFacts;
    }
    out.push_back(std::move(fact));
  }
  facts = std::move(out);
}

void ReverseIndex::declareAttributes(std::vector<ast::AttrDecl>& out) {
  for (const auto& pr : d_.preds) {
    if (!indexed_.count(pr.name)) continue;
    ast::AttrDecl a;
    a.loc = pr.loc;
    a.name = attribute(pr.name);
    a.isStatic = !pr.written;
    a.owner = d_.internalType(pr.argTypes[1]);
    a.isSet = true;
    a.derived = true;
    a.typeName = d_.internalType(pr.argTypes[0]);
    out.push_back(std::move(a));
    ++stats_.predicates;
  }
}

}  // namespace hatp::hddl
