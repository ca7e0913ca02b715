// The intermediate form's queries (ir.hpp).
#include "hddl/ir.hpp"

#include <algorithm>

namespace hatp::hddl {

namespace {

void freeVars(const SExprs& s, uint32_t n, std::vector<std::string_view>& bound,
              std::set<std::string>& out, uint32_t depth) {
  if (depth > kMaxNesting) return;
  if (!s.isList(n)) {
    std::string_view a = s.atom(n);
    if (isVariable(a) && std::find(bound.begin(), bound.end(), a) == bound.end())
      out.insert(std::string(a));
    return;
  }
  std::string_view h = s.head(n);
  if ((ieq(h, "forall") || ieq(h, "exists")) && s.size(n) == 3 && s.isList(s.child(n, 1))) {
    size_t mark = bound.size();
    uint32_t vars = s.child(n, 1);
    for (uint32_t i = 0; i < s.size(vars); ++i) {
      std::string_view v = s.atom(s.child(vars, i));
      if (isVariable(v)) bound.push_back(v);
    }
    freeVars(s, s.child(n, 2), bound, out, depth + 1);
    bound.resize(mark);
    return;
  }
  for (uint32_t i = 0; i < s.size(n); ++i) freeVars(s, s.child(n, i), bound, out, depth + 1);
}

}  // namespace

bool Declarations::isSubtype(std::string_view t, std::string_view ancestor) const {
  if (t == ancestor) return true;
  auto it = typeIndex.find(t);
  auto at = typeIndex.find(ancestor);
  if (it == typeIndex.end() || at == typeIndex.end()) return false;
  uint32_t cur = it->second;
  for (size_t steps = 0; steps <= types.size() && cur != kNone; ++steps) {
    if (cur == at->second) return true;
    cur = types[cur].parentIndex;
  }
  return false;
}

bool Declarations::typesOverlap(const std::string& a, const std::string& b) const {
  return a.empty() || b.empty() || isSubtype(a, b) || isSubtype(b, a);
}

std::string Declarations::internalType(const std::string& name) const {
  auto it = typeIndex.find(name);
  return it == typeIndex.end() ? std::string() : types[it->second].internal;
}

const PredRec* Declarations::binaryAtom(const Cond& c, std::string_view& first,
                                        std::string_view& second) const {
  const SExprs& s = *c.s;
  uint32_t n = c.node;
  if (!s.isList(n) || s.size(n) != 3 || s.isList(s.child(n, 1)) || s.isList(s.child(n, 2)))
    return nullptr;
  auto p = predIndex.find(s.head(n));
  if (p == predIndex.end() || preds[p->second].argTypes.size() != 2) return nullptr;
  first = renamedBy(c, s.atom(s.child(n, 1)));
  second = renamedBy(c, s.atom(s.child(n, 2)));
  return &preds[p->second];
}

const Var* findVar(const Scope& scope, std::string_view name) {
  for (auto it = scope.rbegin(); it != scope.rend(); ++it)
    if (it->name == name) return &*it;
  return nullptr;
}

void conjuncts(const SExprs& s, uint32_t n, std::vector<uint32_t>& out, uint32_t depth) {
  if (s.isList(n) && s.size(n) == 0) return;
  if (depth < kMaxNesting && ieq(s.head(n), "and")) {
    for (uint32_t i = 1; i < s.size(n); ++i) conjuncts(s, s.child(n, i), out, depth + 1);
    return;
  }
  out.push_back(n);
}

std::set<std::string> freeVars(const SExprs& s, uint32_t n) {
  std::vector<std::string_view> bound;
  std::set<std::string> out;
  freeVars(s, n, bound, out, 0);
  return out;
}

Cond ownCondition(const SExprs& s, uint32_t n) {
  return {&s, n, nullptr, freeVars(s, n)};
}

std::string_view renamedBy(const Cond& c, std::string_view a) {
  if (!c.rename || !isVariable(a)) return a;
  auto it = c.rename->find(std::string(a));
  return it == c.rename->end() ? a : std::string_view(it->second);
}

void condText(const Cond& c, uint32_t n, std::string& out, uint32_t depth) {
  const SExprs& s = *c.s;
  if (!s.isList(n)) {
    out += renamedBy(c, s.atom(n));
    out += ' ';
    return;
  }
  out += '(';
  if (depth < kMaxNesting)
    for (uint32_t i = 0; i < s.size(n); ++i) condText(c, s.child(n, i), out, depth + 1);
  out += ')';
}

}  // namespace hatp::hddl
