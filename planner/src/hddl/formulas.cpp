// The HDDL translator's terms, formulas, effects and actions (translator.hpp).
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include "hddl/syntax.hpp"
#include "hddl/translator.hpp"

namespace hatp::hddl {

// ---------------------------------------------------------------- terms and formulas
std::string_view Translator::renamed(std::string_view a) const {
  if (!rename_ || !isVariable(a)) return a;
  auto it = rename_->find(std::string(a));
  return it == rename_->end() ? a : std::string_view(it->second);
}

ast::ExprPtr Translator::term(const SExprs& s, uint32_t n, const Scope& scope) {
  if (s.isList(n)) {
    sink_.error(
        s.loc(n),
        "expected a variable or a constant, found a list (function terms are not supported)");
    return nameExpr("?", s.loc(n));
  }
  std::string_view a = renamed(s.atom(n));
  if (isVariable(a)) {
    if (!findVar(scope, a)) sink_.error(s.loc(n), "unknown variable " + quoted(a));
  } else if (!decl_.entityIndex.count(a)) {
    sink_.error(s.loc(n), "unknown constant or object " + quoted(a));
  }
  return nameExpr(std::string(a), s.loc(n));
}

std::string Translator::termType(const SExprs& s, uint32_t n, const Scope& scope) const {
  if (s.isList(n)) return "";
  std::string_view a = renamed(s.atom(n));
  if (isVariable(a)) {
    const Var* v = findVar(scope, a);
    return v ? v->type : "";
  }
  auto it = decl_.entityIndex.find(a);
  return it == decl_.entityIndex.end() ? "" : decl_.entities[it->second].type;
}

const PredRec* Translator::predicate(const SExprs& s, uint32_t n) {
  std::string_view name = s.head(n);
  auto it = decl_.predIndex.find(name);
  if (it == decl_.predIndex.end()) {
    static const char* const kNumeric[] = {"<", ">", "<=", ">=", "+", "-", "*", "/"};
    for (const char* k : kNumeric)
      if (name == k) {
        sink_.error(s.loc(n), "numeric expressions (" + std::string(k) + ") are not supported");
        return nullptr;
      }
    sink_.error(s.loc(n), "unknown predicate " + quoted(name));
    return nullptr;
  }
  const PredRec& p = decl_.preds[it->second];
  if (s.size(n) - 1 != p.argTypes.size()) {
    sink_.error(s.loc(n), "predicate " + quoted(name) + " takes " +
                              std::to_string(p.argTypes.size()) + " arguments, " +
                              std::to_string(s.size(n) - 1) + " given");
    return nullptr;
  }
  return &p;
}

void Translator::checkArgType(const SExprs& s, uint32_t arg, const Scope& scope,
                              const std::string& expected, const std::string& what) {
  std::string t = termType(s, arg, scope);
  if (t.empty() || decl_.isSubtype(t, expected)) return;
  sink_.error(s.loc(arg), quoted(s.atom(arg)) + " has type " + quoted(t) + ", " + what +
                              " expects " + quoted(expected) + " (or a subtype)");
}

ast::ExprPtr Translator::packCall(const SExprs& s, uint32_t n, const Scope& scope) {
  auto call = mkExpr(ast::Expr::Kind::Call, s.loc(n));
  call->text = kPack;
  for (uint32_t i = 2; i < s.size(n); ++i) call->args.push_back(term(s, s.child(n, i), scope));
  return call;
}

void Translator::checkAtomArgs(const SExprs& s, uint32_t n, const PredRec& p, const Scope& scope) {
  for (uint32_t i = 1; i < s.size(n); ++i)
    checkArgType(s, s.child(n, i), scope, p.argTypes[i - 1], "predicate " + quoted(p.name));
}

ast::ExprPtr Translator::atomCondition(const SExprs& s, uint32_t n, const Scope& scope) {
  SourceLoc loc = s.loc(n);
  const PredRec* p = predicate(s, n);
  if (!p) return boolExpr(false, loc);
  checkAtomArgs(s, n, *p, scope);
  size_t k = p->argTypes.size();
  if (k == 0) return attrExpr(nameExpr(kWorld, loc), p->name, loc);
  ast::ExprPtr first = term(s, s.child(n, 1), scope);
  if (k == 1) return attrExpr(std::move(first), p->name, loc);
  ast::ExprPtr elem = k == 2 ? term(s, s.child(n, 2), scope) : packCall(s, n, scope);
  return binaryExpr(">>", std::move(elem), attrExpr(std::move(first), p->name, loc), loc);
}

std::vector<TypedName> Translator::quantified(const SExprs& s, uint32_t n) {
  auto vars = typedList(s, n, 0, true);
  for (auto& v : vars) {
    if (v.type.empty()) v.type = "object";
    typeRef(v.type, v.loc);
  }
  if (vars.empty()) sink_.error(s.loc(n), "a quantifier needs at least one variable");
  return vars;
}

ast::ExprPtr Translator::formula(const SExprs& s, uint32_t n, Scope& scope, uint32_t depth) {
  SourceLoc loc = s.loc(n);
  if (depth > kMaxNesting) {
    sink_.error(loc, "formula nested more than " + std::to_string(kMaxNesting) + " levels deep");
    return boolExpr(false, loc);
  }
  if (!s.isList(n)) {
    sink_.error(loc, "expected a formula in parentheses, found " + quoted(s.atom(n)));
    return boolExpr(false, loc);
  }
  if (s.size(n) == 0) return boolExpr(true, loc);
  std::string_view h = s.head(n);
  if (h.empty()) {
    sink_.error(loc, "expected a predicate or a connective (and, or, not...) after '('");
    return boolExpr(false, loc);
  }
  uint32_t argc = s.size(n) - 1;
  auto arity = [&](uint32_t want) {
    if (argc == want) return true;
    sink_.error(loc, quoted(h) + " takes " + std::to_string(want) +
                         (want == 1 ? " argument, " : " arguments, ") + std::to_string(argc) +
                         " given");
    return false;
  };
  if (ieq(h, "and")) {
    if (argc == 0) return boolExpr(true, loc);
    if (argc == 1) return formula(s, s.child(n, 1), scope, depth + 1);
    auto e = mkExpr(ast::Expr::Kind::Or, loc);  // one alternative: a conjunction
    e->blocks.emplace_back();
    for (uint32_t i = 1; i <= argc; ++i)
      e->blocks[0].push_back(formula(s, s.child(n, i), scope, depth + 1));
    return e;
  }
  if (ieq(h, "or")) {
    if (argc == 0) return boolExpr(false, loc);
    auto e = mkExpr(ast::Expr::Kind::Or, loc);
    for (uint32_t i = 1; i <= argc; ++i) {
      e->blocks.emplace_back();
      e->blocks.back().push_back(formula(s, s.child(n, i), scope, depth + 1));
    }
    return e;
  }
  if (ieq(h, "not")) {
    if (!arity(1)) return boolExpr(false, loc);
    return notExpr(formula(s, s.child(n, 1), scope, depth + 1), loc);
  }
  if (ieq(h, "imply")) {
    if (!arity(2)) return boolExpr(false, loc);
    auto e = mkExpr(ast::Expr::Kind::Or, loc);
    e->blocks.resize(2);
    e->blocks[0].push_back(notExpr(formula(s, s.child(n, 1), scope, depth + 1), loc));
    e->blocks[1].push_back(formula(s, s.child(n, 2), scope, depth + 1));
    return e;
  }
  if (h == "=") {
    if (!arity(2)) return boolExpr(false, loc);
    return binaryExpr("==", term(s, s.child(n, 1), scope), term(s, s.child(n, 2), scope), loc);
  }
  if (ieq(h, "forall") || ieq(h, "exists")) {
    if (!arity(2)) return boolExpr(false, loc);
    bool forall = ieq(h, "forall");
    auto vars = quantified(s, s.child(n, 1));
    size_t mark = scope.size();
    for (const auto& v : vars) scope.push_back({v.name, v.type});
    ast::ExprPtr body = formula(s, s.child(n, 2), scope, depth + 1);
    scope.resize(mark);
    for (size_t i = vars.size(); i-- > 0;) {
      auto q = mkExpr(forall ? ast::Expr::Kind::Forall : ast::Expr::Kind::Exist, loc);
      q->typeName = typeRef(vars[i].type, vars[i].loc);
      q->varName = vars[i].name;
      q->blocks.resize(2);
      q->blocks[1].push_back(std::move(body));
      body = std::move(q);
    }
    return body;
  }
  if (ieq(h, "when")) {
    sink_.error(loc, "'when' is an effect, not a condition");
    return boolExpr(false, loc);
  }
  return atomCondition(s, n, scope);
}

void Translator::predicatesRead(const SExprs& s, uint32_t n, std::set<std::string>& out,
                                uint32_t depth) const {
  if (!s.isList(n) || depth > kMaxNesting) return;
  std::string_view h = s.head(n);
  if (!h.empty() && decl_.predIndex.count(h)) out.insert(std::string(h));
  for (uint32_t i = 0; i < s.size(n); ++i) predicatesRead(s, s.child(n, i), out, depth + 1);
}

// ---------------------------------------------------------------- effects
ast::Effect Translator::atomEffect(const SExprs& s, uint32_t n, const Scope& scope, bool remove,
                                   EffectContext& ctx) {
  ast::Effect e;
  SourceLoc loc = s.loc(n);
  e.loc = loc;
  e.kind = ast::Effect::Kind::Call;
  e.target = boolExpr(false, loc);
  if (!s.isList(n) || s.head(n).empty()) {
    sink_.error(loc, "expected a literal such as (at ?x ?y) or (not (at ?x ?y))");
    return e;
  }
  const PredRec* p = predicate(s, n);
  if (!p) return e;
  checkAtomArgs(s, n, *p, scope);
  ctx.written.insert(p->name);
  WritePattern w{p->name, {}};
  for (uint32_t i = 1; i < s.size(n); ++i) w.types.push_back(termType(s, s.child(n, i), scope));
  ctx.writes.push_back(std::move(w));
  size_t k = p->argTypes.size();
  ast::ExprPtr object = k == 0 ? nameExpr(kWorld, loc) : term(s, s.child(n, 1), scope);
  e.target = attrExpr(std::move(object), p->name, loc);
  if (k <= 1) {
    e.kind = ast::Effect::Kind::Assign;
    e.value = boolExpr(!remove, loc);
  } else {
    e.kind = remove ? ast::Effect::Kind::Remove : ast::Effect::Kind::Add;
    e.value = k == 2 ? term(s, s.child(n, 2), scope) : packCall(s, n, scope);
  }
  return e;
}

void Translator::effect(const SExprs& s, uint32_t n, Scope& scope, ast::EffectList& dels,
                        ast::EffectList& adds, EffectContext& ctx, uint32_t depth) {
  SourceLoc loc = s.loc(n);
  if (depth > kMaxNesting) {
    sink_.error(loc, "effect nested more than " + std::to_string(kMaxNesting) + " levels deep");
    return;
  }
  if (!s.isList(n)) {
    sink_.error(loc, "expected an effect in parentheses, found " + quoted(s.atom(n)));
    return;
  }
  if (s.size(n) == 0) return;
  std::string_view h = s.head(n);
  uint32_t argc = s.size(n) - 1;
  if (ieq(h, "and")) {
    for (uint32_t i = 1; i <= argc; ++i)
      effect(s, s.child(n, i), scope, dels, adds, ctx, depth + 1);
    return;
  }
  if (ieq(h, "not")) {
    if (argc != 1) {
      sink_.error(loc, "'not' takes 1 argument, " + std::to_string(argc) + " given");
      return;
    }
    dels.push_back(atomEffect(s, s.child(n, 1), scope, true, ctx));
    return;
  }
  if (ieq(h, "forall")) {
    if (argc != 2) {
      sink_.error(loc, "'forall' takes a variable list and an effect");
      return;
    }
    auto vars = quantified(s, s.child(n, 1));
    size_t mark = scope.size();
    for (const auto& v : vars) scope.push_back({v.name, v.type});
    ast::EffectList d, a;
    effect(s, s.child(n, 2), scope, d, a, ctx, depth + 1);
    scope.resize(mark);
    for (ast::EffectList* list : {&d, &a}) {
      if (list->empty()) continue;
      ast::EffectList body = std::move(*list);
      for (size_t i = vars.size(); i-- > 0;) {
        ast::Effect f;
        f.kind = ast::Effect::Kind::Forall;
        f.loc = loc;
        f.typeName = typeRef(vars[i].type, vars[i].loc);
        f.varName = vars[i].name;
        f.thenEffects = std::move(body);
        body.clear();
        body.push_back(std::move(f));
      }
      for (auto& e : body) (list == &d ? dels : adds).push_back(std::move(e));
    }
    return;
  }
  if (ieq(h, "when")) {
    if (argc != 2) {
      sink_.error(loc, "'when' takes a condition and an effect");
      return;
    }
    predicatesRead(s, s.child(n, 1), ctx.conditionReads);
    if (ctx.conditionLoc.line == 0) ctx.conditionLoc = loc;
    ast::EffectList d, a;
    effect(s, s.child(n, 2), scope, d, a, ctx, depth + 1);
    for (ast::EffectList* list : {&d, &a}) {
      if (list->empty()) continue;
      ast::Effect f;
      f.kind = ast::Effect::Kind::If;
      f.loc = loc;
      std::vector<uint32_t> cs;
      conjuncts(s, s.child(n, 1), cs);
      for (uint32_t c : cs) f.condition.push_back(formula(s, c, scope, depth + 1));
      f.thenEffects = std::move(*list);
      (list == &d ? dels : adds).push_back(std::move(f));
    }
    return;
  }
  if (ieq(h, "increase") && argc == 2 && totalCost_ && s.isList(s.child(n, 1)) &&
      s.size(s.child(n, 1)) == 1 && s.head(s.child(n, 1)) == "total-cost") {
    uint32_t v = s.child(n, 2);
    std::string_view text = s.isList(v) ? std::string_view() : s.atom(v);
    int64_t c = -1;
    auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), c);
    if (text.empty() || ec != std::errc() || end != text.data() + text.size() || c < 0 || depth > 2)
      sink_.error(s.loc(v),
                  "expected a non-negative integer cost in (increase (total-cost) N)"
                  " at the top of the effect");
    else
      ctx.cost += c;
    return;
  }
  static const char* const kNumeric[] = {"increase", "decrease", "assign", "scale-up",
                                         "scale-down"};
  for (const char* k : kNumeric)
    if (ieq(h, k)) {
      sink_.error(loc, "numeric effects (" + std::string(k) + ") are not supported");
      return;
    }
  adds.push_back(atomEffect(s, n, scope, false, ctx));
}

// ---------------------------------------------------------------- actions
void Translator::action(const SExprs& s, uint32_t n) {
  ast::ActionDecl a;
  if (!nameOf(s, n, "action", a.name)) return;
  a.loc = s.loc(n);
  Scope scope = scopeOf(decl_.actionSigs[a.name].params);
  for (const auto& p : decl_.actionSigs[a.name].params)
    a.params.push_back({p.loc, typeRef(p.type.empty() ? "object" : p.type, p.loc), p.name});
  uint32_t pre = kNone, eff = kNone;
  for (const auto& [key, value] : fields(s, n, 2, "action")) {
    if (key == ":parameters") {
      // read with the signature
    } else if (key == ":precondition") {
      pre = value;
    } else if (key == ":effect") {
      eff = value;
    } else {
      sink_.error(s.loc(value), "unknown or unsupported action field " + quoted(key));
    }
  }
  ActionInfo& info = decl_.actionInfo[a.name];
  for (const auto& p : decl_.actionSigs[a.name].params) info.params.push_back(p.name);
  info.precondition = pre;
  if (pre != kNone) {
    std::vector<uint32_t> cs;
    conjuncts(s, pre, cs);
    for (uint32_t c : cs) a.preconditions.push_back(formula(s, c, scope, 1));
  }
  if (eff != kNone) {
    ast::EffectList dels, adds;
    EffectContext ctx;
    effect(s, eff, scope, dels, adds, ctx, 1);
    for (const auto& p : ctx.conditionReads)
      if (ctx.written.count(p)) {
        sink_.error(ctx.conditionLoc, "a conditional effect of " + quoted(a.name) + " reads " +
                                          quoted(p) +
                                          ", which the action also changes: not supported");
        break;
      }
    for (const auto& p : ctx.written) decl_.preds[decl_.predIndex[p]].written = true;
    info.writes = std::move(ctx.writes);
    for (auto& e : dels) a.effects.push_back(std::move(e));
    for (auto& e : adds) a.effects.push_back(std::move(e));
    if (totalCost_) a.cost = intExpr(ctx.cost, a.loc);
  }
  if (totalCost_ && !a.cost) a.cost = intExpr(0, a.loc);
  out_.program.actions.push_back(std::move(a));
}

}  // namespace hatp::hddl
