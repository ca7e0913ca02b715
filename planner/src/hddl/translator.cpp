// The HDDL translator's reading of the sections and declarations, and its entry point
// (translator.hpp).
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

#include "hddl/syntax.hpp"

namespace hatp::hddl {

void Translator::readDomain(const SExprs& s) {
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

void Translator::readProblem(const SExprs& s) {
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

void Translator::build(const SExprs& dom, const SExprs& prob) {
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

// ---------------------------------------------------------------- helpers
void Translator::unsupported(const SExprs& s, uint32_t n, const std::string& what) {
  sink_.error(s.loc(n), what + " is not supported");
}

void Translator::setOnce(const SExprs& s, uint32_t sec, uint32_t& slot, const char* what) {
  if (slot != kNone) sink_.error(s.loc(sec), std::string("a second ") + what + " section");
  slot = sec;
}

bool Translator::reserved(const SExprs& s, uint32_t n, std::string_view name) {
  if (name.size() >= 2 && name.substr(0, 2) == "__") {
    sink_.error(s.loc(n), "names starting with '__' are reserved: " + quoted(name));
    return true;
  }
  return false;
}

bool Translator::defineForm(const SExprs& s, const char* kind, uint32_t& root, std::string& name) {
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
  if (s.top.size() > 1) sink_.error(s.loc(s.top[1]), "unexpected text after the (define ...) form");
  uint32_t what = s.size(root) > 1 ? s.child(root, 1) : root;
  if (s.size(root) < 2 || !ieq(s.head(what), kind) || s.size(what) != 2 ||
      s.isList(s.child(what, 1))) {
    sink_.error(s.loc(what), std::string("expected (") + kind + " NAME) after 'define'");
    return false;
  }
  name = std::string(s.atom(s.child(what, 1)));
  return true;
}

void Translator::requirements(const SExprs& s, uint32_t sec) {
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

void Translator::functionsSection(const SExprs& s, uint32_t sec) {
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

void Translator::metricSection(const SExprs& s, uint32_t sec) {
  if (s.size(sec) != 3 || !ieq(s.atom(s.child(sec, 1)), "minimize") || !s.isList(s.child(sec, 2)) ||
      s.size(s.child(sec, 2)) != 1 || s.head(s.child(sec, 2)) != "total-cost")
    unsupported(s, sec, "a metric other than (:metric minimize (total-cost))");
}

std::vector<TypedName> Translator::typedList(const SExprs& s, uint32_t list, uint32_t start,
                                             bool variables) {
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
TypeRec* Translator::declareType(const std::string& name, SourceLoc loc) {
  auto it = decl_.typeIndex.find(name);
  if (it != decl_.typeIndex.end()) return &decl_.types[it->second];
  decl_.typeIndex[name] = static_cast<uint32_t>(decl_.types.size());
  decl_.types.push_back({name, "", loc, {}, {}});
  return &decl_.types.back();
}

void Translator::typesSection(const SExprs& s, uint32_t sec) {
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

void Translator::entitiesSection(const SExprs& s, uint32_t sec, const char* what) {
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

void Translator::predicatesSection(const SExprs& s, uint32_t sec) {
  for (uint32_t i = 1; i < s.size(sec); ++i) {
    uint32_t p = s.child(sec, i);
    std::string_view name = s.head(p);
    if (name.empty()) {
      sink_.error(s.loc(p), "expected a predicate declaration such as (at ?x - thing ?l - place)");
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

std::vector<std::pair<std::string, uint32_t>> Translator::fields(const SExprs& s, uint32_t n,
                                                                 uint32_t start, const char* what) {
  std::vector<std::pair<std::string, uint32_t>> out;
  for (uint32_t i = start; i < s.size(n); ++i) {
    uint32_t k = s.child(n, i);
    if (s.isList(k) || s.atom(k).empty() || s.atom(k)[0] != ':') {
      sink_.error(s.loc(k), std::string("expected a keyword such as :parameters in this ") + what);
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

bool Translator::nameOf(const SExprs& s, uint32_t n, const char* what, std::string& name) {
  if (s.size(n) < 2 || s.isList(s.child(n, 1))) {
    sink_.error(s.loc(n), std::string("expected the name of the ") + what);
    return false;
  }
  name = std::string(s.atom(s.child(n, 1)));
  return !reserved(s, s.child(n, 1), name);
}

void Translator::taskSection(const SExprs& s, uint32_t sec) {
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

void Translator::actionSignature(const SExprs& s, uint32_t sec) {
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

void Translator::finishTypes() {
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
    if (std::find(objectAncestors.begin(), objectAncestors.end(), t.name) != objectAncestors.end())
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

std::string Translator::typeRef(const std::string& name, SourceLoc loc) {
  auto it = decl_.typeIndex.find(name);
  if (it == decl_.typeIndex.end()) {
    if (unknownTypes_.insert(name).second) sink_.error(loc, "unknown type " + quoted(name));
    return "";
  }
  return decl_.types[it->second].internal;
}

Scope Translator::scopeOf(const std::vector<TypedName>& params) {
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

// ---------------------------------------------------------------- the syntax tree's declarations
void Translator::emitDeclarations() {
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

void translate(const SExprs& domain, const SExprs& problem, const HddlOptions& options,
               HddlTranslation& out, DiagnosticSink& sink) {
  Translator t(out, sink, options);
  t.readDomain(domain);
  t.readProblem(problem);
  sink.throwIfErrors();
  t.build(domain, problem);
}

}  // namespace hatp::hddl
