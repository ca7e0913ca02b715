// The HDDL translator: reads the domain and the problem into the intermediate form (ir.hpp)
// and translates them into the HATP syntax tree, running the transformations (pullup.cpp,
// binding_order.cpp, reverse_index.cpp) as passes. See hatp/hddl.hpp for the mapping.
#include "hddl/translator.hpp"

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

#include "hddl/binding_order.hpp"
#include "hddl/ir.hpp"
#include "hddl/pullup.hpp"
#include "hddl/reverse_index.hpp"
#include "hddl/syntax.hpp"

namespace hatp::hddl {

namespace {

// What one action's effects read in `when` conditions and write.
struct EffectContext {
  std::set<std::string> conditionReads, written;
  std::vector<WritePattern> writes;
  SourceLoc conditionLoc;
  int64_t cost = 0;  // the sum of `(increase (total-cost) N)` (action costs)
};

class Translator {
 public:
  Translator(HddlTranslation& out, DiagnosticSink& sink, const HddlOptions& options)
      : out_(out), sink_(sink), opt_(options), pullup_(decl_), order_(decl_), index_(decl_) {}

  void readDomain(const SExprs& s) {
    uint32_t root;
    if (!defineForm(s, "domain", root, out_.domainName)) return;
    for (uint32_t i = 2; i < s.size(root); ++i) {
      uint32_t sec = s.child(root, i);
      std::string_view key = s.head(sec);
      if (key.empty()) {
        sink_.error(s.loc(sec),
                    "expected a section such as (:types ...), (:action ...) or (:method ...)");
        continue;
      }
      if (ieq(key, ":requirements"))
        requirements(s, sec);
      else if (ieq(key, ":types"))
        typesSection(s, sec);
      else if (ieq(key, ":constants"))
        entitiesSection(s, sec, "constant");
      else if (ieq(key, ":predicates"))
        predicatesSection(s, sec);
      else if (ieq(key, ":task"))
        taskSection(s, sec);
      else if (ieq(key, ":action"))
        actionSignature(s, sec);
      else if (ieq(key, ":method"))
        methods_.push_back(sec);
      else if (ieq(key, ":functions"))
        functionsSection(s, sec);
      else if (ieq(key, ":durative-action"))
        unsupported(s, sec, "durative actions (:durative-action)");
      else if (ieq(key, ":derived"))
        unsupported(s, sec, "derived predicates (:derived)");
      else if (ieq(key, ":constraints"))
        unsupported(s, sec, "domain constraints (:constraints)");
      else
        sink_.error(s.loc(sec), "unknown or unsupported domain section " + quoted(key));
    }
  }

  void readProblem(const SExprs& s) {
    uint32_t root;
    if (!defineForm(s, "problem", root, out_.problemName)) return;
    for (uint32_t i = 2; i < s.size(root); ++i) {
      uint32_t sec = s.child(root, i);
      std::string_view key = s.head(sec);
      if (key.empty()) {
        sink_.error(s.loc(sec),
                    "expected a section such as (:objects ...), (:htn ...) or (:init ...)");
        continue;
      }
      if (ieq(key, ":domain")) {
        if (s.size(sec) != 2 || s.isList(s.child(sec, 1))) {
          sink_.error(s.loc(sec), "expected (:domain NAME)");
        } else if (!out_.domainName.empty() && s.atom(s.child(sec, 1)) != out_.domainName) {
          sink_.warning(s.loc(s.child(sec, 1)),
                        "the problem names domain " + quoted(s.atom(s.child(sec, 1))) +
                            " but the domain file defines " + quoted(out_.domainName));
        }
      } else if (ieq(key, ":requirements"))
        requirements(s, sec);
      else if (ieq(key, ":objects"))
        entitiesSection(s, sec, "object");
      else if (ieq(key, ":htn"))
        setOnce(s, sec, htn_, ":htn");
      else if (ieq(key, ":init"))
        setOnce(s, sec, init_, ":init");
      else if (ieq(key, ":goal"))
        setOnce(s, sec, goal_, ":goal");
      else if (ieq(key, ":constraints"))
        unsupported(s, sec, "problem constraints (:constraints)");
      else if (ieq(key, ":metric"))
        metricSection(s, sec);
      else
        sink_.error(s.loc(sec), "unknown or unsupported problem section " + quoted(key));
    }
  }

  void build(const SExprs& dom, const SExprs& prob) {
    decl_.domain = &dom;
    finishTypes();
    decl_.entities.push_back({kWorld, kWorldType, {}});
    decl_.entityIndex[kWorld] = static_cast<uint32_t>(decl_.entities.size() - 1);
    for (uint32_t a : actions_) action(dom, a);
    for (uint32_t m : methods_) method(dom, m);
    finishMethods();
    placeholderMethods();
    if (htn_ != kNone) htn(prob, htn_);
    if (init_ != kNone) init(prob, init_);
    index_.mirrorFacts(out_.program.facts);
    if (goal_ != kNone) stateGoal(prob, goal_);
    for (auto& a : out_.program.actions) index_.mirrorEffects(a.effects);
    emitDeclarations();
    out_.stats = {pullup_.stats(), order_.stats(), index_.stats()};
  }

 private:
  // ---------------------------------------------------------------- helpers
  void unsupported(const SExprs& s, uint32_t n, const std::string& what) {
    sink_.error(s.loc(n), what + " is not supported");
  }

  void setOnce(const SExprs& s, uint32_t sec, uint32_t& slot, const char* what) {
    if (slot != kNone) sink_.error(s.loc(sec), std::string("a second ") + what + " section");
    slot = sec;
  }

  bool reserved(const SExprs& s, uint32_t n, std::string_view name) {
    if (name.size() >= 2 && name.substr(0, 2) == "__") {
      sink_.error(s.loc(n), "names starting with '__' are reserved: " + quoted(name));
      return true;
    }
    return false;
  }

  // (define (KIND NAME) ...)
  bool defineForm(const SExprs& s, const char* kind, uint32_t& root, std::string& name) {
    if (s.top.empty()) {
      sink_.error({s.file, 1, 1},
                  std::string("empty file: expected (define (") + kind + " NAME) ...)");
      return false;
    }
    root = s.top[0];
    if (!ieq(s.head(root), "define")) {
      sink_.error(s.loc(root), std::string("expected (define (") + kind + " NAME) ...)");
      return false;
    }
    if (s.top.size() > 1)
      sink_.error(s.loc(s.top[1]), "unexpected text after the (define ...) form");
    uint32_t what = s.size(root) > 1 ? s.child(root, 1) : root;
    if (s.size(root) < 2 || !ieq(s.head(what), kind) || s.size(what) != 2 ||
        s.isList(s.child(what, 1))) {
      sink_.error(s.loc(what), std::string("expected (") + kind + " NAME) after 'define'");
      return false;
    }
    name = std::string(s.atom(s.child(what, 1)));
    return true;
  }

  void requirements(const SExprs& s, uint32_t sec) {
    static const char* const kUnsupported[] = {
        ":durative-actions",  ":duration-inequalities", ":numeric-fluents",        ":fluents",
        ":object-fluents",    ":derived-predicates",    ":timed-initial-literals", ":preferences",
        ":continuous-effects"};
    for (uint32_t i = 1; i < s.size(sec); ++i) {
      uint32_t r = s.child(sec, i);
      for (const char* u : kUnsupported)
        if (ieq(s.atom(r), u))
          sink_.warning(s.loc(r), "requirement " + quoted(s.atom(r)) +
                                      " is not supported (ignored unless used)");
    }
  }

  // Action costs (PDDL 3.1 :action-costs): `(:functions (total-cost) - number)` only. With it,
  // an action costs the sum of its `(increase (total-cost) N)` effects (0 without one).
  void functionsSection(const SExprs& s, uint32_t sec) {
    for (uint32_t i = 1; i < s.size(sec); ++i) {
      uint32_t f = s.child(sec, i);
      if (s.isList(f) && s.size(f) == 1 && s.head(f) == "total-cost") {
        totalCost_ = true;
      } else if (!s.isList(f) && s.atom(f) == "-" && i + 1 < s.size(sec) &&
                 ieq(s.atom(s.child(sec, i + 1)), "number")) {
        ++i;
      } else {
        unsupported(s, f, "numeric fluents other than (total-cost)");
      }
    }
  }

  void metricSection(const SExprs& s, uint32_t sec) {
    if (s.size(sec) != 3 || !ieq(s.atom(s.child(sec, 1)), "minimize") ||
        !s.isList(s.child(sec, 2)) || s.size(s.child(sec, 2)) != 1 ||
        s.head(s.child(sec, 2)) != "total-cost")
      unsupported(s, sec, "a metric other than (:metric minimize (total-cost))");
  }

  // `a b - t c ?x - u`: names with their types ("" when none is given), from child `start`.
  std::vector<TypedName> typedList(const SExprs& s, uint32_t list, uint32_t start, bool variables) {
    std::vector<TypedName> out;
    if (!s.isList(list)) {
      sink_.error(s.loc(list), variables ? "expected a parameter list such as (?x - type)"
                                         : "expected a list of names");
      return out;
    }
    size_t untyped = 0;
    for (uint32_t i = start; i < s.size(list); ++i) {
      uint32_t c = s.child(list, i);
      if (s.isList(c)) {
        sink_.error(s.loc(c), variables ? "expected a variable (?name)" : "expected a name");
        continue;
      }
      std::string_view a = s.atom(c);
      if (a == "-") {
        if (i + 1 >= s.size(list)) {
          sink_.error(s.loc(c), "expected a type after '-'");
          break;
        }
        uint32_t t = s.child(list, ++i);
        if (s.isList(t)) {
          if (ieq(s.head(t), "either"))
            unsupported(s, t, "union types (either ...)");
          else
            sink_.error(s.loc(t), "expected a type name after '-'");
          continue;
        }
        if (untyped == out.size()) sink_.error(s.loc(c), "'-' must follow at least one name");
        for (size_t k = untyped; k < out.size(); ++k) out[k].type = std::string(s.atom(t));
        untyped = out.size();
        continue;
      }
      if (variables && !isVariable(a)) {
        sink_.error(s.loc(c), "expected a variable (?name), found " + quoted(a));
        continue;
      }
      if (!variables && isVariable(a)) {
        sink_.error(s.loc(c), "expected a name, found the variable " + quoted(a));
        continue;
      }
      out.push_back({std::string(a), "", s.loc(c)});
    }
    return out;
  }

  // ---------------------------------------------------------------- declarations
  TypeRec* declareType(const std::string& name, SourceLoc loc) {
    auto it = decl_.typeIndex.find(name);
    if (it != decl_.typeIndex.end()) return &decl_.types[it->second];
    decl_.typeIndex[name] = static_cast<uint32_t>(decl_.types.size());
    decl_.types.push_back({name, "", loc, {}, {}});
    return &decl_.types.back();
  }

  void typesSection(const SExprs& s, uint32_t sec) {
    for (const auto& t : typedList(s, sec, 1, false)) {
      if (t.name.size() >= 2 && t.name.substr(0, 2) == "__") {
        sink_.error(t.loc, "names starting with '__' are reserved: " + quoted(t.name));
        continue;
      }
      declareType(t.name, t.loc);
      if (t.type.empty()) continue;
      declareType(t.type, t.loc);
      TypeRec& rec = decl_.types[decl_.typeIndex[t.name]];
      if (rec.parent.empty()) {
        rec.parent = t.type;
        rec.parentLoc = t.loc;
      } else if (rec.parent != t.type) {
        sink_.error(t.loc, "type " + quoted(t.name) + " is declared with two parents (" +
                               quoted(rec.parent) + " and " + quoted(t.type) +
                               "): multiple inheritance is not supported");
      }
    }
  }

  void entitiesSection(const SExprs& s, uint32_t sec, const char* what) {
    for (auto& e : typedList(s, sec, 1, false)) {
      if (e.name.size() >= 2 && e.name.substr(0, 2) == "__") {
        sink_.error(e.loc, "names starting with '__' are reserved: " + quoted(e.name));
        continue;
      }
      std::string type = e.type.empty() ? "object" : e.type;
      auto it = decl_.entityIndex.find(e.name);
      if (it != decl_.entityIndex.end()) {
        if (decl_.entities[it->second].type != type)
          sink_.error(e.loc, std::string(what) + " " + quoted(e.name) +
                                 " is already declared with type " +
                                 quoted(decl_.entities[it->second].type));
        continue;  // a problem may repeat the domain's constants
      }
      decl_.entityIndex[e.name] = static_cast<uint32_t>(decl_.entities.size());
      decl_.entities.push_back({e.name, type, e.loc});
    }
  }

  void predicatesSection(const SExprs& s, uint32_t sec) {
    for (uint32_t i = 1; i < s.size(sec); ++i) {
      uint32_t p = s.child(sec, i);
      std::string_view name = s.head(p);
      if (name.empty()) {
        sink_.error(s.loc(p),
                    "expected a predicate declaration such as (at ?x - thing ?l - place)");
        continue;
      }
      if (reserved(s, p, name)) continue;
      PredRec rec;
      rec.name = std::string(name);
      rec.loc = s.loc(p);
      for (const auto& a : typedList(s, p, 1, true))
        rec.argTypes.push_back(a.type.empty() ? "object" : a.type);
      if (decl_.predIndex.count(rec.name)) {
        sink_.error(rec.loc, "predicate " + quoted(name) + " is declared twice");
        continue;
      }
      decl_.predIndex[rec.name] = static_cast<uint32_t>(decl_.preds.size());
      decl_.preds.push_back(std::move(rec));
    }
  }

  // Reads `:key value` pairs from child `start` on.
  std::vector<std::pair<std::string, uint32_t>> fields(const SExprs& s, uint32_t n, uint32_t start,
                                                       const char* what) {
    std::vector<std::pair<std::string, uint32_t>> out;
    for (uint32_t i = start; i < s.size(n); ++i) {
      uint32_t k = s.child(n, i);
      if (s.isList(k) || s.atom(k).empty() || s.atom(k)[0] != ':') {
        sink_.error(s.loc(k),
                    std::string("expected a keyword such as :parameters in this ") + what);
        continue;
      }
      if (i + 1 >= s.size(n)) {
        sink_.error(s.loc(k), "missing value after " + quoted(s.atom(k)));
        break;
      }
      std::string key(s.atom(k));
      std::transform(key.begin(), key.end(), key.begin(),
                     [](unsigned char c) { return std::tolower(c); });
      out.push_back({key, s.child(n, ++i)});
    }
    return out;
  }

  bool nameOf(const SExprs& s, uint32_t n, const char* what, std::string& name) {
    if (s.size(n) < 2 || s.isList(s.child(n, 1))) {
      sink_.error(s.loc(n), std::string("expected the name of the ") + what);
      return false;
    }
    name = std::string(s.atom(s.child(n, 1)));
    return !reserved(s, s.child(n, 1), name);
  }

  void taskSection(const SExprs& s, uint32_t sec) {
    Signature sig;
    if (!nameOf(s, sec, "task", sig.name)) return;
    sig.loc = s.loc(sec);
    for (const auto& [key, value] : fields(s, sec, 2, "task")) {
      if (key == ":parameters")
        sig.params = typedList(s, value, 0, true);
      else
        sink_.error(s.loc(value), "unknown task field " + quoted(key));
    }
    if (decl_.tasks.count(sig.name)) {
      sink_.error(sig.loc, "task " + quoted(sig.name) + " is declared twice");
      return;
    }
    decl_.taskOrder.push_back(sig.name);
    decl_.tasks[sig.name] = std::move(sig);
  }

  void actionSignature(const SExprs& s, uint32_t sec) {
    Signature sig;
    if (!nameOf(s, sec, "action", sig.name)) return;
    sig.loc = s.loc(sec);
    for (const auto& [key, value] : fields(s, sec, 2, "action"))
      if (key == ":parameters") sig.params = typedList(s, value, 0, true);
    if (decl_.actionSigs.count(sig.name)) {
      sink_.error(sig.loc, "action " + quoted(sig.name) + " is declared twice");
      return;
    }
    decl_.actionSigs[sig.name] = std::move(sig);
    actions_.push_back(sec);
  }

  // Types without a parent derive from `object` (unless `object` derives from them); every
  // type gets an internal name that collides with no entity and no built-in type.
  void finishTypes() {
    declareType("object", {});
    std::vector<std::string> objectAncestors;
    for (std::string cur = "object"; objectAncestors.size() <= decl_.types.size();) {
      const TypeRec& r = decl_.types[decl_.typeIndex[cur]];
      if (r.parent.empty() || !decl_.typeIndex.count(r.parent)) break;
      cur = r.parent;
      objectAncestors.push_back(cur);
    }
    for (auto& t : decl_.types) {
      if (t.name == "object" || !t.parent.empty()) continue;
      if (std::find(objectAncestors.begin(), objectAncestors.end(), t.name) !=
          objectAncestors.end())
        continue;
      t.parent = "object";
    }
    for (auto& t : decl_.types) {
      auto it = decl_.typeIndex.find(t.parent);
      t.parentIndex = it == decl_.typeIndex.end() ? kNone : it->second;
    }
    std::unordered_set<std::string> entityNames;
    for (const auto& e : decl_.entities) entityNames.insert(e.name);
    for (auto& t : decl_.types) {
      bool clash = t.name == "int" || t.name == "bool" || t.name == "string" || t.name == "Agent" ||
                   entityNames.count(t.name);
      t.internal = clash ? "__type_" + t.name : t.name;
    }
  }

  // The internal name of a type used in the domain or problem ("" and an error if unknown).
  std::string typeRef(const std::string& name, SourceLoc loc) {
    auto it = decl_.typeIndex.find(name);
    if (it == decl_.typeIndex.end()) {
      if (unknownTypes_.insert(name).second) sink_.error(loc, "unknown type " + quoted(name));
      return "";
    }
    return decl_.types[it->second].internal;
  }

  Scope scopeOf(const std::vector<TypedName>& params) {
    Scope scope;
    for (const auto& p : params) {
      std::string type = p.type.empty() ? "object" : p.type;
      typeRef(type, p.loc);
      for (const auto& v : scope)
        if (v.name == p.name)
          sink_.error(p.loc, "parameter " + quoted(p.name) + " is declared twice");
      scope.push_back({p.name, type});
    }
    return scope;
  }

  // ---------------------------------------------------------------- terms and formulas
  // A variable's name under the renaming of a pulled-up condition (itself without one).
  std::string_view renamed(std::string_view a) const {
    if (!rename_ || !isVariable(a)) return a;
    auto it = rename_->find(std::string(a));
    return it == rename_->end() ? a : std::string_view(it->second);
  }

  ast::ExprPtr term(const SExprs& s, uint32_t n, const Scope& scope) {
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

  // The static type of a term (HDDL name), "" if unknown.
  std::string termType(const SExprs& s, uint32_t n, const Scope& scope) const {
    if (s.isList(n)) return "";
    std::string_view a = renamed(s.atom(n));
    if (isVariable(a)) {
      const Var* v = findVar(scope, a);
      return v ? v->type : "";
    }
    auto it = decl_.entityIndex.find(a);
    return it == decl_.entityIndex.end() ? "" : decl_.entities[it->second].type;
  }

  const PredRec* predicate(const SExprs& s, uint32_t n) {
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

  // Checks that an argument's static type fits a parameter's (an error otherwise: the HATP
  // compiler types every expression).
  void checkArgType(const SExprs& s, uint32_t arg, const Scope& scope, const std::string& expected,
                    const std::string& what) {
    std::string t = termType(s, arg, scope);
    if (t.empty() || decl_.isSubtype(t, expected)) return;
    sink_.error(s.loc(arg), quoted(s.atom(arg)) + " has type " + quoted(t) + ", " + what +
                                " expects " + quoted(expected) + " (or a subtype)");
  }

  ast::ExprPtr packCall(const SExprs& s, uint32_t n, const Scope& scope) {
    auto call = mkExpr(ast::Expr::Kind::Call, s.loc(n));
    call->text = kPack;
    for (uint32_t i = 2; i < s.size(n); ++i) call->args.push_back(term(s, s.child(n, i), scope));
    return call;
  }

  void checkAtomArgs(const SExprs& s, uint32_t n, const PredRec& p, const Scope& scope) {
    for (uint32_t i = 1; i < s.size(n); ++i)
      checkArgType(s, s.child(n, i), scope, p.argTypes[i - 1], "predicate " + quoted(p.name));
  }

  // A predicate atom as a condition.
  ast::ExprPtr atomCondition(const SExprs& s, uint32_t n, const Scope& scope) {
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

  // Variables of a quantifier's list, with their types.
  std::vector<TypedName> quantified(const SExprs& s, uint32_t n) {
    auto vars = typedList(s, n, 0, true);
    for (auto& v : vars) {
      if (v.type.empty()) v.type = "object";
      typeRef(v.type, v.loc);
    }
    if (vars.empty()) sink_.error(s.loc(n), "a quantifier needs at least one variable");
    return vars;
  }

  ast::ExprPtr formula(const SExprs& s, uint32_t n, Scope& scope, uint32_t depth) {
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

  // Predicates a formula reads.
  void predicatesRead(const SExprs& s, uint32_t n, std::set<std::string>& out,
                      uint32_t depth = 0) const {
    if (!s.isList(n) || depth > kMaxNesting) return;
    std::string_view h = s.head(n);
    if (!h.empty() && decl_.predIndex.count(h)) out.insert(std::string(h));
    for (uint32_t i = 0; i < s.size(n); ++i) predicatesRead(s, s.child(n, i), out, depth + 1);
  }

  // ---------------------------------------------------------------- effects
  ast::Effect atomEffect(const SExprs& s, uint32_t n, const Scope& scope, bool remove,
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

  void effect(const SExprs& s, uint32_t n, Scope& scope, ast::EffectList& dels,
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
      if (text.empty() || ec != std::errc() || end != text.data() + text.size() || c < 0 ||
          depth > 2)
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
  void action(const SExprs& s, uint32_t n) {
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

  // ---------------------------------------------------------------- task networks
  // Subtasks and their order, as HATP task calls. Returns false when they are not totally
  // ordered (only possible when partial order is allowed).
  // Any length: the compiler runs a body of more than 64 subtasks in sequence.
  bool taskNetwork(const SExprs& s, uint32_t subs, uint32_t ordering, bool ordered,
                   const Scope& scope, std::vector<ast::TaskCall>& out, const std::string& where,
                   SourceLoc whereLoc) {
    struct Sub {
      std::string label;
      uint32_t call;
    };
    std::vector<Sub> list;
    if (subs != kNone) {
      if (!s.isList(subs)) {
        sink_.error(s.loc(subs), "expected a list of subtasks");
        return true;
      }
      std::vector<uint32_t> items;
      if (ieq(s.head(subs), "and")) {
        for (uint32_t i = 1; i < s.size(subs); ++i) items.push_back(s.child(subs, i));
      } else if (s.size(subs) > 0) {
        items.push_back(subs);
      }
      for (uint32_t item : items) {
        if (!s.isList(item) || s.size(item) == 0 || s.isList(s.child(item, 0))) {
          sink_.error(s.loc(item),
                      "expected a subtask such as (task0 (drive ?v ?a ?b)) or (drive ?v ?a ?b)");
          continue;
        }
        if (s.size(item) == 2 && s.isList(s.child(item, 1)))
          list.push_back({std::string(s.atom(s.child(item, 0))), s.child(item, 1)});
        else
          list.push_back({"", item});
      }
    }
    std::unordered_map<std::string, size_t> labels;
    for (size_t i = 0; i < list.size(); ++i) {
      if (list[i].label.empty()) continue;
      if (!labels.emplace(list[i].label, i).second)
        sink_.error(s.loc(list[i].call),
                    "subtask label " + quoted(list[i].label) + " is used twice in " + where);
    }
    size_t count = list.size();
    std::vector<std::vector<size_t>> preds(count);
    if (ordered) {
      for (size_t i = 1; i < count; ++i) preds[i].push_back(i - 1);
      if (ordering != kNone && s.size(ordering) > 0)
        sink_.error(s.loc(ordering), "ordering constraints with ordered subtasks in " + where);
    } else if (ordering != kNone) {
      std::vector<uint32_t> items;
      if (!s.isList(ordering)) {
        sink_.error(s.loc(ordering), "expected ordering constraints such as (and (< task0 task1))");
      } else if (ieq(s.head(ordering), "and")) {
        for (uint32_t i = 1; i < s.size(ordering); ++i) items.push_back(s.child(ordering, i));
      } else if (s.size(ordering) > 0) {
        items.push_back(ordering);
      }
      for (uint32_t item : items) {
        if (s.size(item) != 3 || s.head(item) != "<" || s.isList(s.child(item, 1)) ||
            s.isList(s.child(item, 2))) {
          sink_.error(s.loc(item), "expected an ordering constraint (< label1 label2)");
          continue;
        }
        auto a = labels.find(std::string(s.atom(s.child(item, 1))));
        auto b = labels.find(std::string(s.atom(s.child(item, 2))));
        if (a == labels.end() || b == labels.end()) {
          uint32_t bad = a == labels.end() ? s.child(item, 1) : s.child(item, 2);
          sink_.error(s.loc(bad), "no subtask is labelled " + quoted(s.atom(bad)) + " in " + where);
          continue;
        }
        if (a->second == b->second) {
          sink_.error(s.loc(item), "subtask " + quoted(a->first) + " cannot come before itself");
          continue;
        }
        preds[b->second].push_back(a->second);
      }
    }
    // Topological order (Kahn, smallest index first); total when exactly one subtask is ready
    // at every step.
    std::vector<std::vector<size_t>> succs(count);
    std::vector<size_t> waiting(count, 0);
    for (size_t i = 0; i < count; ++i) {
      std::sort(preds[i].begin(), preds[i].end());
      preds[i].erase(std::unique(preds[i].begin(), preds[i].end()), preds[i].end());
      waiting[i] = preds[i].size();
      for (size_t j : preds[i]) succs[j].push_back(i);
    }
    std::set<size_t> ready;
    for (size_t i = 0; i < count; ++i)
      if (waiting[i] == 0) ready.insert(i);
    std::vector<size_t> order;
    bool total = true;
    std::string unordered;
    while (order.size() < count) {
      if (ready.empty()) {
        sink_.error(whereLoc, "the ordering constraints of " + where + " form a cycle");
        return true;
      }
      if (ready.size() > 1 && total) {
        total = false;
        auto name = [&](size_t i) {
          return list[i].label.empty() ? "#" + std::to_string(i + 1) : list[i].label;
        };
        unordered =
            quoted(name(*ready.begin())) + " and " + quoted(name(*std::next(ready.begin())));
      }
      size_t next = *ready.begin();
      ready.erase(ready.begin());
      order.push_back(next);
      for (size_t j : succs[next])
        if (--waiting[j] == 0) ready.insert(j);
    }
    if (!total && !opt_.allowPartialOrder) {
      sink_.error(whereLoc, "partial order is not supported (total-order fragment): subtasks " +
                                unordered + " of " + where + " are not ordered");
      return true;
    }
    auto label = [&](size_t i) {
      return list[i].label.empty() ? "__" + std::to_string(i) : list[i].label;
    };
    std::vector<size_t> emit = order;
    if (!total) {
      emit.clear();
      for (size_t i = 0; i < count; ++i) emit.push_back(i);
    }
    for (size_t k = 0; k < emit.size(); ++k) {
      size_t i = emit[k];
      uint32_t call = list[i].call;
      ast::TaskCall tc;
      tc.loc = s.loc(call);
      tc.label = label(i);
      tc.name = std::string(s.head(call));
      if (total) {
        if (k > 0) tc.after.push_back({label(emit[k - 1]), tc.loc});
      } else {
        for (size_t j : preds[i]) tc.after.push_back({label(j), tc.loc});
      }
      const Signature* sig = nullptr;
      if (auto it = decl_.tasks.find(tc.name); it != decl_.tasks.end())
        sig = &it->second;
      else if (auto at = decl_.actionSigs.find(tc.name); at != decl_.actionSigs.end())
        sig = &at->second;
      if (!sig) {
        sink_.error(tc.loc, "unknown task or action " + quoted(tc.name));
        continue;
      }
      if (sig->params.size() != s.size(call) - 1) {
        sink_.error(tc.loc, quoted(tc.name) + " takes " + std::to_string(sig->params.size()) +
                                " arguments, " + std::to_string(s.size(call) - 1) + " given");
        continue;
      }
      for (uint32_t a = 1; a < s.size(call); ++a) {
        uint32_t arg = s.child(call, a);
        tc.args.push_back(term(s, arg, scope));
        const auto& param = sig->params[a - 1];
        checkArgType(s, arg, scope, param.type.empty() ? "object" : param.type, quoted(tc.name));
      }
      out.push_back(std::move(tc));
    }
    return total;
  }

  // ---------------------------------------------------------------- conditions and bindings
  ast::ExprPtr translate(const Cond& c, Scope& scope) {
    rename_ = c.rename.get();
    ast::ExprPtr e = formula(*c.s, c.node, scope, 1);
    rename_ = nullptr;
    return e;
  }

  // `(p ?x A)` as `?x >> A.__inv_p`; p gets its reverse index.
  ast::ExprPtr translateInverse(const Cond& c, Scope& scope) {
    const SExprs& s = *c.s;
    uint32_t n = c.node;
    rename_ = c.rename.get();
    SourceLoc loc = s.loc(n);
    const PredRec* p = predicate(s, n);
    ast::ExprPtr e = boolExpr(false, loc);
    if (p) {
      checkAtomArgs(s, n, *p, scope);
      index_.use(p->name);
      e = binaryExpr(">>", term(s, s.child(n, 1), scope),
                     attrExpr(term(s, s.child(n, 2), scope), ReverseIndex::attribute(p->name), loc),
                     loc);
    }
    rename_ = nullptr;
    return e;
  }

  // Binds `vars` with SELECTs whose conditions hold the conjuncts bound at that point;
  // conjuncts over the already bound variables go to `pre`.
  void bindings(const std::vector<Cond>& conds, const std::vector<Var>& declared,
                const std::set<std::string>& used, Scope& scope, ast::Block& pre,
                std::vector<ast::Binding>& out, SourceLoc loc) {
    std::vector<Var> vars = opt_.orderBindings ? order_.order(conds, declared, scope) : declared;
    std::vector<std::vector<const Cond*>> at(vars.size() + 1);
    for (const Cond& c : conds) {
      size_t pos = 0;
      for (const auto& v : c.vars)
        for (size_t i = 0; i < vars.size(); ++i)
          if (vars[i].name == v) pos = std::max(pos, i + 1);
      at[pos].push_back(&c);
    }
    for (const Cond* c : at[0]) pre.push_back(translate(*c, scope));
    for (size_t i = 0; i < vars.size(); ++i) {
      ast::Binding b;
      b.loc = loc;
      b.var = vars[i].name;
      b.typeName = typeRef(vars[i].type, loc);
      scope.push_back(vars[i]);
      const Cond* inverse = opt_.reverseIndex ? index_.generator(at[i + 1], vars[i].name) : nullptr;
      for (const Cond* c : at[i + 1])
        b.condition.push_back(c == inverse ? translateInverse(*c, scope) : translate(*c, scope));
      // A parameter nothing mentions only needs to exist: its first candidate will do.
      b.kind = used.count(b.var) || !b.condition.empty() ? ast::Binding::Kind::Select
                                                         : ast::Binding::Kind::SelectOnce;
      out.push_back(std::move(b));
    }
  }

  // Variables the subtasks of a network mention.
  void subtaskVars(const SExprs& s, uint32_t subs, std::set<std::string>& out) const {
    if (subs == kNone) return;
    for (const auto& v : freeVars(s, subs)) out.insert(v);
  }

  // ---------------------------------------------------------------- methods
  void method(const SExprs& s, uint32_t n) {
    std::string methodName;
    if (!nameOf(s, n, "method", methodName)) return;
    SourceLoc loc = s.loc(n);
    std::vector<TypedName> params;
    uint32_t head = kNone, subs = kNone, ordering = kNone;
    bool ordered = false;
    std::vector<uint32_t> conds;
    std::vector<uint32_t> condSources;
    for (const auto& [key, value] : fields(s, n, 2, "method")) {
      if (key == ":parameters")
        params = typedList(s, value, 0, true);
      else if (key == ":task")
        head = value;
      else if (key == ":precondition" || key == ":constraints")
        condSources.push_back(value);
      else if (key == ":ordered-subtasks" || key == ":ordered-tasks")
        subs = value, ordered = true;
      else if (key == ":subtasks" || key == ":tasks")
        subs = value;
      else if (key == ":ordering" || key == ":order")
        ordering = value;
      else
        sink_.error(s.loc(value), "unknown or unsupported method field " + quoted(key));
    }
    for (uint32_t c : condSources) conjuncts(s, c, conds);
    if (head == kNone || s.head(head).empty()) {
      sink_.error(loc, "method " + quoted(methodName) + " needs a :task such as (deliver ?p ?l)");
      return;
    }
    std::string taskName(s.head(head));
    auto ti = decl_.tasks.find(taskName);
    if (ti == decl_.tasks.end()) {
      sink_.error(s.loc(head),
                  decl_.actionSigs.count(taskName)
                      ? quoted(taskName) + " is an action: a method decomposes an abstract task"
                      : "unknown task " + quoted(taskName) + " (declare it with (:task ...))");
      return;
    }
    const Signature& task = ti->second;
    if (task.params.size() != s.size(head) - 1) {
      sink_.error(s.loc(head), "task " + quoted(taskName) + " takes " +
                                   std::to_string(task.params.size()) + " arguments, " +
                                   std::to_string(s.size(head) - 1) + " given");
      return;
    }
    Scope all = scopeOf(params);
    ast::MethodDecl md;
    md.name = taskName;
    md.loc = loc;
    ast::Decomposition dd;
    dd.name = methodName;
    dd.loc = loc;
    Scope scope;
    std::set<std::string> headVars;
    std::vector<ast::ExprPtr> headChecks;
    for (uint32_t i = 1; i < s.size(head); ++i) {
      uint32_t arg = s.child(head, i);
      std::string taskType = task.params[i - 1].type.empty() ? "object" : task.params[i - 1].type;
      std::string_view a = s.atom(arg);
      const Var* v = isVariable(a) ? findVar(all, a) : nullptr;
      if (v && !headVars.count(v->name)) {
        headVars.insert(v->name);
        md.params.push_back({s.loc(arg), typeRef(v->type, s.loc(arg)), v->name});
        scope.push_back(*v);
        continue;
      }
      if (isVariable(a) && !v) {
        sink_.error(s.loc(arg),
                    "variable " + quoted(a) + " of the task is not among the method's :parameters");
        continue;
      }
      // A constant or a repeated variable: a fresh parameter equal to it.
      std::string fresh = "?__arg" + std::to_string(i);
      md.params.push_back({s.loc(arg), typeRef(taskType, s.loc(arg)), fresh});
      headChecks.push_back(
          binaryExpr("==", nameExpr(fresh, s.loc(arg)), term(s, arg, all), s.loc(arg)));
      scope.push_back({fresh, taskType});
    }
    for (auto& c : headChecks) dd.preconditions.push_back(std::move(c));
    std::vector<Var> extra;
    for (const auto& v : all)
      if (!headVars.count(v.name)) extra.push_back(v);
    std::set<std::string> used;
    subtaskVars(s, subs, used);
    for (uint32_t c : conds)
      for (const auto& v : freeVars(s, c)) {
        if (!findVar(all, v))
          sink_.error(s.loc(c),
                      "unknown variable " + quoted(v) + " in method " + quoted(methodName));
        used.insert(v);
      }
    Scope body = scope;
    body.insert(body.end(), extra.begin(), extra.end());
    bool total = taskNetwork(s, subs, ordering, ordered, body, dd.tasks,
                             "method " + quoted(methodName), loc);
    PendingMethod pm;
    for (uint32_t c : conds) pm.own.push_back(ownCondition(s, c));
    for (uint32_t i = 1; i < s.size(head); ++i) {
      std::string_view a = s.atom(s.child(head, i));
      bool first = isVariable(a) &&
                   std::find(pm.headVars.begin(), pm.headVars.end(), a) == pm.headVars.end();
      pm.headVars.push_back(first ? std::string(a) : std::string());
    }
    pm.md = std::move(md);
    pm.dd = std::move(dd);
    pm.task = taskName;
    pm.extra = std::move(extra);
    pm.used = std::move(used);
    pm.scope = std::move(scope);
    pm.body = std::move(body);
    pm.loc = loc;
    pm.total = total;
    pending_.push_back(std::move(pm));
  }

  // The methods' conditions (with the pullup), bindings and declarations, in file order.
  void finishMethods() {
    if (opt_.pullup) pullup_.prepare(pending_);
    for (auto& pm : pending_) {
      std::vector<Cond> conds =
          opt_.pullup && pm.total ? pullup_.conditions(pm.dd.tasks, pm.own, pm.body) : pm.own;
      bindings(conds, pm.extra, pm.used, pm.scope, pm.dd.preconditions, pm.dd.bindings, pm.loc);
      pm.md.decompositions.push_back(std::move(pm.dd));
      methodTasks_.insert(pm.task);
      out_.program.methods.push_back(std::move(pm.md));
    }
    pending_.clear();
  }

  // A method that never applies, with the task's own parameter types.
  ast::MethodDecl placeholder(const Signature& sig) {
    ast::MethodDecl md;
    md.name = sig.name;
    md.loc = sig.loc;
    for (const auto& p : sig.params)
      md.params.push_back({p.loc, typeRef(p.type.empty() ? "object" : p.type, p.loc), p.name});
    ast::Decomposition dd;
    dd.name = "__no_method";
    dd.loc = sig.loc;
    dd.preconditions.push_back(boolExpr(false, sig.loc));
    md.decompositions.push_back(std::move(dd));
    return md;
  }

  // An abstract task without methods cannot be achieved: it gets a placeholder. So does, as its
  // first method, a task one of whose methods narrows a parameter's type (the method applies
  // only to arguments of the narrower type, which the search checks): the HATP compiler then
  // checks call sites against no single method's types, and the verifier reads arguments with
  // the task's types.
  void placeholderMethods() {
    std::set<std::string> narrowed;
    for (const auto& md : out_.program.methods) {
      const Signature& sig = decl_.tasks[md.name];
      for (size_t i = 0; i < md.params.size() && i < sig.params.size(); ++i) {
        std::string taskType = sig.params[i].type.empty() ? "object" : sig.params[i].type;
        if (!decl_.isSubtype(taskType, hddlType(md.params[i].typeName))) narrowed.insert(md.name);
      }
    }
    std::vector<ast::MethodDecl> methods;
    std::set<std::string> placed;
    for (auto& md : out_.program.methods) {
      if (narrowed.count(md.name) && placed.insert(md.name).second)
        methods.push_back(placeholder(decl_.tasks[md.name]));
      methods.push_back(std::move(md));
    }
    for (const auto& name : decl_.taskOrder)
      if (!methodTasks_.count(name)) methods.push_back(placeholder(decl_.tasks[name]));
    out_.program.methods = std::move(methods);
  }

  // The HDDL name of an internal type name.
  std::string hddlType(const std::string& internal) const {
    for (const auto& t : decl_.types)
      if (t.internal == internal) return t.name;
    return internal;
  }

  // ---------------------------------------------------------------- problem
  void htn(const SExprs& s, uint32_t n) {
    std::vector<TypedName> params;
    uint32_t subs = kNone, ordering = kNone;
    bool ordered = false;
    std::vector<uint32_t> conds;
    for (const auto& [key, value] : fields(s, n, 1, ":htn")) {
      if (key == ":parameters")
        params = typedList(s, value, 0, true);
      else if (key == ":ordered-subtasks" || key == ":ordered-tasks")
        subs = value, ordered = true;
      else if (key == ":subtasks" || key == ":tasks")
        subs = value;
      else if (key == ":ordering" || key == ":order")
        ordering = value;
      else if (key == ":constraints")
        conjuncts(s, value, conds);
      else
        sink_.error(s.loc(value), "unknown or unsupported :htn field " + quoted(key));
    }
    Scope all = scopeOf(params);
    SourceLoc loc = s.loc(n);
    if (params.empty() && conds.empty()) {
      std::vector<ast::TaskCall> calls;
      Scope none;
      if (taskNetwork(s, subs, ordering, ordered, none, calls, "the initial task network", loc)) {
        for (const auto& c : calls) {
          HddlGoalTask g;
          g.name = c.name;
          g.loc = c.loc;
          for (const auto& a : c.args) g.args.push_back(a->text);
          out_.goal.push_back(std::move(g));
        }
        return;
      }
    }
    // Parameters, constraints or a partial order: a hidden task whose one method is the network.
    ast::MethodDecl md;
    md.name = kTopTask;
    md.loc = loc;
    ast::Decomposition dd;
    dd.name = kTopTask;
    dd.loc = loc;
    std::set<std::string> used;
    subtaskVars(s, subs, used);
    for (uint32_t c : conds)
      for (const auto& v : freeVars(s, c)) used.insert(v);
    bool total =
        taskNetwork(s, subs, ordering, ordered, all, dd.tasks, "the initial task network", loc);
    std::vector<Cond> condList;
    for (uint32_t c : conds) condList.push_back(ownCondition(s, c));
    if (opt_.pullup && total) condList = pullup_.conditions(dd.tasks, condList, all);
    Scope scope;
    bindings(condList, all, used, scope, dd.preconditions, dd.bindings, loc);
    md.decompositions.push_back(std::move(dd));
    out_.program.methods.push_back(std::move(md));
    out_.goal.push_back({kTopTask, {}, loc});
  }

  int64_t entityId(std::string_view name) const {
    auto it = decl_.entityIndex.find(name);
    return it == decl_.entityIndex.end() ? -1 : static_cast<int64_t>(it->second);
  }

  void init(const SExprs& s, uint32_t n) {
    const double radix = static_cast<double>(decl_.entities.size());
    for (uint32_t i = 1; i < s.size(n); ++i) {
      uint32_t f = s.child(n, i);
      SourceLoc loc = s.loc(f);
      std::string_view h = s.head(f);
      if (h.empty()) {
        sink_.error(loc, "expected a ground atom such as (at truck1 depot)");
        continue;
      }
      if (ieq(h, "not")) {
        sink_.error(loc,
                    "negative literals in :init are not needed (everything not listed is false)");
        continue;
      }
      if (h == "=") {
        // (= (total-cost) 0): the initial cost.
        if (totalCost_ && s.size(f) == 3 && s.isList(s.child(f, 1)) && s.size(s.child(f, 1)) == 1 &&
            s.head(s.child(f, 1)) == "total-cost" && !s.isList(s.child(f, 2)) &&
            s.atom(s.child(f, 2)) == "0")
          continue;
        sink_.error(loc, "numeric fluents in :init are not supported");
        continue;
      }
      const PredRec* p = predicate(s, f);
      if (!p) continue;
      std::vector<int64_t> ids;
      bool ok = true;
      for (uint32_t a = 1; a < s.size(f); ++a) {
        uint32_t arg = s.child(f, a);
        std::string_view name = s.atom(arg);
        int64_t id = s.isList(arg) || isVariable(name) ? -1 : entityId(name);
        if (id < 0) {
          sink_.error(s.loc(arg), s.isList(arg) || isVariable(name)
                                      ? std::string("expected an object name")
                                      : "unknown object " + quoted(name));
          ok = false;
          continue;
        }
        if (!decl_.isSubtype(decl_.entities[id].type, p->argTypes[a - 1])) {
          sink_.error(s.loc(arg), quoted(name) + " has type " + quoted(decl_.entities[id].type) +
                                      ", predicate " + quoted(p->name) + " expects " +
                                      quoted(p->argTypes[a - 1]));
          ok = false;
        }
        ids.push_back(id);
      }
      if (!ok) continue;
      ast::FactAssign fact;
      fact.loc = loc;
      fact.attr = p->name;
      size_t k = ids.size();
      fact.entity = k == 0 ? kWorld : decl_.entities[ids[0]].name;
      if (k <= 1) {
        fact.value = boolExpr(true, loc);
      } else if (k == 2) {
        fact.add = true;
        fact.value = nameExpr(decl_.entities[ids[1]].name, loc);
      } else {
        fact.add = true;
        double packed = 0;
        for (size_t a = 1; a < k; ++a) packed = packed * radix + static_cast<double>(ids[a]);
        fact.value = intExpr(static_cast<int64_t>(packed), loc);
      }
      out_.program.facts.push_back(std::move(fact));
    }
  }

  void stateGoal(const SExprs& s, uint32_t n) {
    if (s.size(n) != 2) {
      sink_.error(s.loc(n), "expected (:goal FORMULA)");
      return;
    }
    ast::ActionDecl a;
    a.name = kGoalAction;
    a.loc = s.loc(n);
    Scope scope;
    std::vector<uint32_t> cs;
    conjuncts(s, s.child(n, 1), cs);
    for (uint32_t c : cs) a.preconditions.push_back(formula(s, c, scope, 1));
    out_.program.actions.push_back(std::move(a));
    out_.goal.push_back({kGoalAction, {}, s.loc(n)});
  }

  // ---------------------------------------------------------------- declarations
  void emitDeclarations() {
    ast::Program& p = out_.program;
    p.types.push_back({{}, kWorldType, ""});
    for (const auto& t : decl_.types) {
      std::string parent;
      if (!t.parent.empty()) {
        auto it = decl_.typeIndex.find(t.parent);
        parent = it == decl_.typeIndex.end() ? t.parent : decl_.types[it->second].internal;
      }
      p.types.push_back({t.loc, t.internal, parent});
    }
    for (const auto& e : decl_.entities) {
      auto it = decl_.typeIndex.find(e.type);
      if (it == decl_.typeIndex.end() && e.type != kWorldType) {
        sink_.error(e.loc, "unknown type " + quoted(e.type) + " for " + quoted(e.name));
        continue;
      }
      p.entities.push_back(
          {e.loc, e.name, e.type == kWorldType ? kWorldType : decl_.types[it->second].internal});
    }
    // The packing radix is the entity count; k-ary predicates need radix^(k-1) < 2^53.
    const double radix = static_cast<double>(decl_.entities.size());
    for (const auto& pr : decl_.preds) {
      ast::AttrDecl a;
      a.loc = pr.loc;
      a.name = pr.name;
      a.isStatic = !pr.written;
      size_t k = pr.argTypes.size();
      a.owner = k == 0 ? kWorldType : typeRef(pr.argTypes[0], pr.loc);
      a.isSet = k >= 2;
      a.typeName = k <= 1 ? "bool" : k == 2 ? typeRef(pr.argTypes[1], pr.loc) : "int";
      if (k >= 3) {
        double range = 1;
        for (size_t i = 1; i < k; ++i) range *= radix;
        if (range > 9007199254740992.0)
          sink_.error(pr.loc, "predicate " + quoted(pr.name) + " has too many arguments for " +
                                  std::to_string(decl_.entities.size()) +
                                  " objects (its tuples do not fit 53 bits)");
      }
      p.attributes.push_back(std::move(a));
    }
    index_.declareAttributes(p.attributes);
  }

  HddlTranslation& out_;
  DiagnosticSink& sink_;
  const HddlOptions& opt_;
  Declarations decl_;
  Pullup pullup_;
  BindingOrder order_;
  ReverseIndex index_;
  // The renaming of the pulled-up condition being translated (null: none).
  const std::unordered_map<std::string, std::string>* rename_ = nullptr;
  std::vector<PendingMethod> pending_;
  std::vector<uint32_t> actions_, methods_;
  std::set<std::string> methodTasks_;
  std::set<std::string> unknownTypes_;  // reported once each
  bool totalCost_ = false;              // (:functions (total-cost)): action costs
  uint32_t htn_ = kNone, init_ = kNone, goal_ = kNone;
};

}  // namespace

void translate(const SExprs& domain, const SExprs& problem, const HddlOptions& options,
               HddlTranslation& out, DiagnosticSink& sink) {
  Translator t(out, sink, options);
  t.readDomain(domain);
  t.readProblem(problem);
  sink.throwIfErrors();
  t.build(domain, problem);
}

}  // namespace hatp::hddl
