// HATP -> HDDL (docs/hddl-export.md). Works from the compiled Model: dense ids, flat
// expression and effect arrays, source locations on every node for the diagnostics.
#include "hatp/hddl_export.hpp"

#include <algorithm>
#include <bit>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <set>
#include <sstream>

namespace hatp {
namespace {

constexpr size_t kMaxVariants = 16;        // actions: combinations of IF branches
constexpr size_t kMaxLinearisations = 24;  // methods: orders of a partially ordered body

std::string numberText(double v) {
  if (std::floor(v) == v && std::fabs(v) < 1e15) return std::to_string(static_cast<int64_t>(v));
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

std::string sanitize(const std::string& s) {
  std::string out;
  for (char c : s) out += (std::isalnum(static_cast<unsigned char>(c)) || c == '_') ? c : '_';
  if (out.empty()) out = "empty";
  return out;
}

std::string join(const std::vector<std::string>& parts, const char* sep = " ") {
  std::string out;
  for (const auto& p : parts) out += (out.empty() ? "" : sep) + p;
  return out;
}

std::string conj(const std::vector<std::string>& parts) {
  if (parts.empty()) return "(and)";
  if (parts.size() == 1) return parts[0];
  return "(and " + join(parts) + ")";
}

// Variables of a frame, by slot.
struct Ctx {
  std::vector<std::string> slot;
  std::string& operator[](uint32_t s) {
    if (slot.size() <= s) slot.resize(s + 1);
    return slot[s];
  }
};

// Values read through attribute paths: fresh variables bound by `(attr object ?v)`.
struct Paths {
  std::vector<std::string> vars, types, conds;
  std::map<std::string, std::string> byKey;  // "attr object" -> variable
};

// An earlier effect of the action on a set or bool attribute, seen by later conditions.
struct Overlay {
  enum Kind { Add, Remove, Clear, SetTrue, SetFalse } kind = Add;
  AttrId attr = kNone;
  std::string obj, val;
};

class Exporter {
 public:
  explicit Exporter(const Model& m) : m_(m), sink_(&m.sources) {}

  HddlExport run(const Goal& goal, const HddlExportOptions& options) {
    nameVocabulary();
    std::string init = initFacts();
    inDomain_ = true;
    for (uint32_t a = 0; a < m_.actions.size(); ++a) action(a);
    for (uint32_t mi = 0; mi < m_.methods.size(); ++mi) method(mi);
    inDomain_ = false;
    std::string htn = goalNetwork(goal);
    sink_.throwIfErrors();
    HddlExport out;
    out.domain = domainText(options);
    out.problem = problemText(options, init, htn);
    return out;
  }

 private:
  const Model& m_;
  DiagnosticSink sink_;
  bool inDomain_ = false;
  std::vector<std::string> pred_, type_, compound_, actionCall_;
  std::map<SymbolId, std::string> str_;
  std::map<int64_t, std::string> int_;
  std::set<std::string> constNames_;
  std::set<EntityId> domainConsts_;
  std::set<TypeId> before_;
  std::set<std::string> names_;  // tasks, actions and methods
  std::ostringstream tasks_, actions_, methods_;
  int fresh_ = 0;
  const std::vector<Overlay>* overlay_ = nullptr;  // while translating an IF condition

  static bool isConstTerm(const std::string& t) { return !t.empty() && t[0] != '?'; }

  // "(= a b)" simplified: "" when syntactically equal, nullopt when provably different.
  static std::optional<std::string> eqTerm(const std::string& a, const std::string& b) {
    if (a == b) return std::string();
    if (isConstTerm(a) && isConstTerm(b)) return std::nullopt;
    return "(= " + a + " " + b + ")";
  }

  // A set membership or bool attribute after the overlay's effects, in the state before them.
  std::string overlaid(const std::string& atom, AttrId attr, const std::string& obj,
                       const std::string* val) {
    if (!overlay_) return atom;
    std::string f = atom;
    for (const auto& w : *overlay_) {
      if (w.attr != attr) continue;
      std::vector<std::string> eqs;
      auto eo = eqTerm(w.obj, obj);
      if (!eo) continue;
      if (!eo->empty()) eqs.push_back(*eo);
      if (val && w.kind != Overlay::Clear) {
        auto ev = eqTerm(w.val, *val);
        if (!ev) continue;
        if (!ev->empty()) eqs.push_back(*ev);
      }
      std::string same = eqs.empty() ? "(and)" : conj(eqs);
      bool adds = w.kind == Overlay::Add || w.kind == Overlay::SetTrue;
      if (same == "(and)")
        f = adds ? "(and)" : "(or)";
      else
        f = adds ? "(or " + same + " " + f + ")" : "(and (not " + same + ") " + f + ")";
    }
    return f;
  }

  // ------------------------------------------------------------ names
  std::string unique(std::string base) {
    base = sanitize(base);
    std::string n = base;
    for (int k = 2; names_.count(n); ++k) n = base + "_" + std::to_string(k);
    names_.insert(n);
    return n;
  }

  void nameVocabulary() {
    for (const auto& t : m_.types) type_.push_back(sanitize(t.name));
    std::map<std::string, int> count;
    for (const auto& a : m_.attributes) ++count[a.name];
    for (const auto& a : m_.attributes)
      pred_.push_back(count[a.name] > 1 ? sanitize(m_.types[a.owner].name + "_" + a.name)
                                        : sanitize(a.name));
    for (const auto& a : m_.actions) names_.insert(a.name);
    std::map<std::string, int> ccount;
    for (const auto& c : m_.compoundTasks) ++ccount[c.name];
    for (const auto& c : m_.compoundTasks)
      compound_.push_back(ccount[c.name] > 1 ? unique(c.name + "_" + std::to_string(c.arity))
                                             : unique(c.name));
    actionCall_.resize(m_.actions.size());
    for (const auto& e : m_.entities) {
      constNames_.insert(e.name);
      if (e.name == "null" || e.name.rfind("__", 0) == 0)
        sink_.error(e.loc, "entity '" + e.name + "' has a name reserved by the HDDL export");
    }
  }

  std::string strConst(SymbolId id) {
    auto it = str_.find(id);
    if (it != str_.end()) return it->second;
    std::string base = "str_" + sanitize(m_.symbols[id]), n = base;
    for (int k = 2; constNames_.count(n); ++k) n = base + "_" + std::to_string(k);
    constNames_.insert(n);
    return str_[id] = n;
  }

  std::string intConst(int64_t v) {
    auto it = int_.find(v);
    if (it != int_.end()) return it->second;
    std::string base = v < 0 ? "int_m" + std::to_string(-v) : "int_" + std::to_string(v), n = base;
    for (int k = 2; constNames_.count(n); ++k) n = base + "_" + std::to_string(k);
    constNames_.insert(n);
    return int_[v] = n;
  }

  // A value as an HDDL constant; nullopt for booleans and numbers (reported by the caller).
  std::optional<std::string> valueName(ValueType t, Value v) {
    if (v == kNull) return std::string("null");
    switch (t.kind) {
      case BaseKind::Entity:
        if (inDomain_) domainConsts_.insert(static_cast<EntityId>(v));
        return m_.entities[v].name;
      case BaseKind::String:
        return strConst(static_cast<SymbolId>(v));
      case BaseKind::Int:
        return intConst(v);
      default:
        return std::nullopt;
    }
  }

  std::string typeOf(ValueType t, SourceLoc loc, const std::string& what) {
    switch (t.kind) {
      case BaseKind::Entity:
        return type_[t.entityType];
      case BaseKind::String:
        return "hatp_string";
      case BaseKind::Int:
        return "hatp_int";
      default:
        sink_.error(loc, what +
                             " of type bool or number cannot be exported (HDDL parameters "
                             "are objects)");
        return "object";
    }
  }

  // ------------------------------------------------------------ expressions
  const ExprNode& ex(uint32_t e) const { return m_.exprs[e]; }

  void children(uint32_t e, std::vector<uint32_t>& out) const {
    forEachChild(m_, e, [&](uint32_t child) { out.push_back(child); });
  }

  void reads(uint32_t e, std::set<AttrId>& out, int depth = 0) const {
    if (e == kNone || depth > 64) return;
    const ExprNode& n = ex(e);
    if (n.op == Op::AtomGet || n.op == Op::SetHas || n.op == Op::SetSize)
      out.insert(static_cast<AttrId>(n.imm));
    if (n.op == Op::Call && m_.functions[n.imm].body != kNone)
      reads(m_.functions[n.imm].body, out, depth + 1);
    std::vector<uint32_t> kids;
    children(e, kids);
    for (uint32_t k : kids) reads(k, out, depth);
  }

  bool usesSlot(uint32_t e, uint32_t slot) const {
    const ExprNode& n = ex(e);
    if (n.op == Op::Var) return n.a == slot;
    std::vector<uint32_t> kids;
    children(e, kids);
    for (uint32_t k : kids)
      if (usesSlot(k, slot)) return true;
    return false;
  }

  bool isStaticPath(uint32_t e) const {
    const ExprNode& n = ex(e);
    if (n.op == Op::Var || n.op == Op::Const) return true;
    if (n.op != Op::AtomGet) return false;
    return m_.attributes[n.imm].isStatic && isStaticPath(n.a);
  }

  // A constant number (costs): literals, arithmetic, built-ins and in-language functions whose
  // body is constant. `frame` holds the values of a function's parameters.
  std::optional<double> fold(uint32_t e, const std::vector<double>* frame = nullptr,
                             int depth = 0) const {
    if (e == kNone || depth > 32) return std::nullopt;
    const ExprNode& n = ex(e);
    auto two = [&](auto f) -> std::optional<double> {
      auto a = fold(n.a, frame, depth), b = fold(n.b, frame, depth);
      if (!a || !b) return std::nullopt;
      return f(*a, *b);
    };
    switch (n.op) {
      case Op::Const:
        if (n.imm == kNull) return std::nullopt;
        if (n.type.kind == BaseKind::Number) return std::bit_cast<double>(n.imm);
        if (n.type.kind == BaseKind::Int || n.type.kind == BaseKind::Bool)
          return static_cast<double>(n.imm);
        return std::nullopt;
      case Op::Var:
        if (frame && n.a < frame->size()) return (*frame)[n.a];
        return std::nullopt;
      case Op::Add:
        return two([](double a, double b) { return a + b; });
      case Op::Sub:
        return two([](double a, double b) { return a - b; });
      case Op::Mul:
        return two([](double a, double b) { return a * b; });
      case Op::Neg: {
        auto a = fold(n.a, frame, depth);
        if (!a) return std::nullopt;
        return -*a;
      }
      case Op::Call: {
        const FunctionInfo& f = m_.functions[n.imm];
        std::vector<double> args;
        for (uint32_t i = 0; i < n.b; ++i) {
          auto v = fold(m_.lists[n.a + i], frame, depth);
          if (!v) {
            // An argument that is not constant is fine when the body ignores it.
            args.push_back(std::nan(""));
            continue;
          }
          args.push_back(*v);
        }
        if (f.external) {
          for (double a : args)
            if (std::isnan(a)) return std::nullopt;
          if (f.name == "abs" && args.size() == 1) return std::fabs(args[0]);
          if (f.name == "min" && args.size() == 2) return std::min(args[0], args[1]);
          if (f.name == "max" && args.size() == 2) return std::max(args[0], args[1]);
          return std::nullopt;
        }
        if (f.body == kNone) return std::nullopt;
        std::vector<double> inner(std::max<size_t>(f.frameSize, args.size()), std::nan(""));
        std::copy(args.begin(), args.end(), inner.begin());
        auto v = fold(f.body, &inner, depth + 1);
        if (!v || std::isnan(*v)) return std::nullopt;
        return v;
      }
      default:
        return std::nullopt;
    }
  }

  // The first call of a function in an expression, or kNone.
  uint32_t firstCall(uint32_t e) const {
    if (ex(e).op == Op::Call) return e;
    std::vector<uint32_t> kids;
    children(e, kids);
    for (uint32_t k : kids)
      if (uint32_t c = firstCall(k); c != kNone) return c;
    return kNone;
  }

  void unexportable(uint32_t e, const std::string& what) {
    uint32_t call = firstCall(e);
    if (call != kNone) {
      const FunctionInfo& f = m_.functions[ex(call).imm];
      sink_.error(ex(call).loc, "the call of function '" + f.name + "' cannot be exported " + what +
                                    ": HDDL has no evaluable functions" +
                                    (f.external ? " (a C++ function)" : ""));
      return;
    }
    sink_.error(ex(e).loc, "this expression cannot be exported " + what +
                               ": HDDL has no arithmetic and no set sizes");
  }

  // A term: a variable, a constant, or a path whose value a fresh variable holds.
  std::string term(uint32_t e, Ctx& c, Paths& p) {
    const ExprNode& n = ex(e);
    switch (n.op) {
      case Op::Var:
        return c[n.a].empty() ? "?unbound" : c[n.a];
      case Op::Const: {
        auto v = valueName(n.type, n.imm);
        if (v) return *v;
        sink_.error(n.loc, "a bool or number value cannot be an HDDL term here");
        return "null";
      }
      case Op::AtomGet: {
        const AttributeInfo& a = m_.attributes[n.imm];
        if (a.valueType.kind == BaseKind::Bool) {
          sink_.error(n.loc, "the bool attribute '" + a.name +
                                 "' used as a value cannot be exported (only as a condition)");
          return "null";
        }
        std::string obj = term(n.a, c, p);
        std::string key = pred_[n.imm] + " " + obj;
        auto it = p.byKey.find(key);
        if (it != p.byKey.end()) return it->second;
        std::string v = "?hatp_p" + std::to_string(++fresh_);
        p.vars.push_back(v);
        p.types.push_back("object");
        p.conds.push_back("(" + key + " " + v + ")");
        p.byKey[key] = v;
        return v;
      }
      default:
        unexportable(e, "as an HDDL term");
        return "null";
    }
  }

  // `size(E.s) == 0` and the like (emptiness is all HDDL can say about a set's size).
  std::optional<std::string> sizeTest(const ExprNode& n, Ctx& c) {
    if (n.op < Op::Eq || n.op > Op::Ge) return std::nullopt;
    bool left = ex(n.a).op == Op::SetSize;
    if (!left && ex(n.b).op != Op::SetSize) return std::nullopt;
    const ExprNode& sz = ex(left ? n.a : n.b);
    auto k = fold(left ? n.b : n.a);
    Op op = n.op;
    if (!left)
      op = op == Op::Lt   ? Op::Gt
           : op == Op::Gt ? Op::Lt
           : op == Op::Le ? Op::Ge
           : op == Op::Ge ? Op::Le
                          : op;
    // size op k, as "empty" or "not empty"
    std::optional<bool> empty;
    if (k && *k == 0 && (op == Op::Eq || op == Op::Le)) empty = true;
    if (k && *k == 0 && (op == Op::Ne || op == Op::Gt)) empty = false;
    if (k && *k == 1 && op == Op::Lt) empty = true;
    if (k && *k == 1 && op == Op::Ge) empty = false;
    if (!empty || (overlay_ && std::any_of(overlay_->begin(), overlay_->end(),
                                           [&](auto& w) { return w.attr == sz.imm; }))) {
      sink_.error(n.loc,
                  "only emptiness tests of size() (size(E.s) == 0, > 0...) can be "
                  "exported");
      return "(or)";
    }
    Paths p;
    std::string obj = term(sz.a, c, p);
    std::string v = "?hatp_s" + std::to_string(++fresh_);
    std::string f = "(exists (" + v + " - object) (" + pred_[sz.imm] + " " + obj + " " + v + "))";
    return wrap(p, *empty ? "(not " + f + ")" : f);
  }

  static std::string wrap(const Paths& p, const std::string& atom) {
    if (p.vars.empty()) return atom;
    std::vector<std::string> decl;
    for (size_t i = 0; i < p.vars.size(); ++i) decl.push_back(p.vars[i] + " - " + p.types[i]);
    std::vector<std::string> parts = p.conds;
    parts.push_back(atom);
    return "(exists (" + join(decl) + ") " + conj(parts) + ")";
  }

  std::string negate(const std::string& f) {
    if (f == "(and)") return "(or)";
    if (f == "(or)") return "(and)";
    return "(not " + f + ")";
  }

  // A condition as an HDDL formula (errors reported; "(or)" stands in).
  std::string cond(uint32_t e, Ctx& c) {
    if (e == kNone) return "(and)";
    const ExprNode& n = ex(e);
    if (auto f = sizeTest(n, c)) return *f;
    switch (n.op) {
      case Op::Const:
        if (n.type.kind == BaseKind::Bool) return n.imm == 1 ? "(and)" : "(or)";
        break;
      case Op::AtomGet: {
        const AttributeInfo& a = m_.attributes[n.imm];
        if (a.valueType.kind != BaseKind::Bool) break;
        Paths p;
        std::string obj = term(n.a, c, p);
        return wrap(p, overlaid("(" + pred_[n.imm] + " " + obj + ")", static_cast<AttrId>(n.imm),
                                obj, nullptr));
      }
      case Op::SetHas: {
        Paths p;
        std::string elem = term(n.a, c, p);
        std::string obj = term(n.b, c, p);
        return wrap(p, overlaid("(" + pred_[n.imm] + " " + obj + " " + elem + ")",
                                static_cast<AttrId>(n.imm), obj, &elem));
      }
      case Op::Eq:
      case Op::Ne: {
        const ExprNode& l = ex(n.a);
        const ExprNode& r = ex(n.b);
        bool eq = n.op == Op::Eq;
        if (l.type.kind == BaseKind::Bool || r.type.kind == BaseKind::Bool) {
          if (r.op == Op::Const) {
            std::string f = cond(n.a, c);
            return (r.imm == 1) == eq ? f : negate(f);
          }
          if (l.op == Op::Const) {
            std::string f = cond(n.b, c);
            return (l.imm == 1) == eq ? f : negate(f);
          }
          std::string a = cond(n.a, c), b = cond(n.b, c);
          std::string same =
              "(or (and " + a + " " + b + ") (and " + negate(a) + " " + negate(b) + "))";
          return eq ? same : negate(same);
        }
        if (l.type.kind == BaseKind::Number || r.type.kind == BaseKind::Number) {
          auto a = fold(n.a), b = fold(n.b);
          if (a && b) return (*a == *b) == eq ? "(and)" : "(or)";
          unexportable(e, "(a comparison of numbers)");
          return "(or)";
        }
        Paths p;
        // `o.a == x`: the atom's one fact `(a o x)` (null included), no variable needed.
        for (int side = 0; side < 2; ++side) {
          const ExprNode& path = side == 0 ? l : r;
          const ExprNode& other = side == 0 ? r : l;
          if (path.op == Op::AtomGet && (other.op == Op::Var || other.op == Op::Const)) {
            std::string obj = term(path.a, c, p);
            std::string x = term(side == 0 ? n.b : n.a, c, p);
            std::string atom = "(" + pred_[path.imm] + " " + obj + " " + x + ")";
            return wrap(p, eq ? atom : "(not " + atom + ")");
          }
        }
        std::string a = term(n.a, c, p), b = term(n.b, c, p);
        std::string atom = "(= " + a + " " + b + ")";
        return wrap(p, eq ? atom : "(not " + atom + ")");
      }
      case Op::Lt:
      case Op::Le:
      case Op::Gt:
      case Op::Ge: {
        auto a = fold(n.a), b = fold(n.b);
        if (a && b) {
          bool v = n.op == Op::Lt   ? *a < *b
                   : n.op == Op::Le ? *a <= *b
                   : n.op == Op::Gt ? *a > *b
                                    : *a >= *b;
          return v ? "(and)" : "(or)";
        }
        sink_.error(n.loc,
                    "an order comparison (<, <=, >, >=) of values that depend on the "
                    "state or the arguments cannot be exported: HDDL has no arithmetic");
        return "(or)";
      }
      case Op::And:
      case Op::Or: {
        std::vector<std::string> parts;
        for (uint32_t i = 0; i < n.b; ++i) parts.push_back(cond(m_.lists[n.a + i], c));
        if (n.op == Op::And) return conj(parts);
        if (parts.empty()) return "(or)";
        if (parts.size() == 1) return parts[0];
        return "(or " + join(parts) + ")";
      }
      case Op::Not:
        return negate(cond(n.a, c));
      case Op::Exist: {
        std::string v = "?q" + std::to_string(n.a);
        c[n.a] = v;
        return "(exists (" + v + " - " + type_[n.imm] + ") " + cond(n.b, c) + ")";
      }
      case Op::Forall: {
        std::string v = "?q" + std::to_string(n.a);
        c[n.a] = v;
        std::string filter = cond(n.b, c), body = cond(n.c, c);
        return "(forall (" + v + " - " + type_[n.imm] + ") " +
               (filter == "(and)" ? body : "(imply " + filter + " " + body + ")") + ")";
      }
      case Op::Call:
        sink_.error(n.loc, "the call of function '" + m_.functions[n.imm].name +
                               "' in a condition cannot be exported (no HDDL form for "
                               "evaluable predicates)");
        return "(or)";
      default:
        break;
    }
    sink_.error(n.loc,
                "this condition cannot be exported (arithmetic and size have no HDDL "
                "form)");
    return "(or)";
  }

  // ------------------------------------------------------------ actions
  struct Variant {
    std::vector<std::string> conds;
    std::vector<uint32_t> effects;  // Assign, Add, Remove, Forall, in order
    Paths extras;                   // values read through paths: extra action parameters
    std::vector<Overlay> overlay;   // set and bool changes so far
  };

  // A primitive effect ready to write, with what it adds and deletes for the conflict check.
  struct Write {
    uint32_t node = 0;
    AttrId attr = kNone;
    bool simple = true;  // not a FORALL
    bool atom = false;   // atom assignment: deletes the old value, adds the new one
    bool positive = false;
    std::string obj, val, text;
    std::set<AttrId> adds, dels;
    bool dropped = false;
    bool clear = false;  // empties the set of obj
  };

  void writesOf(uint32_t id, std::set<AttrId>& out) const {
    const EffectNode& n = m_.effects[id];
    if (n.attr != kNone) out.insert(n.attr);
    for (uint32_t i = n.thenBegin; i < n.thenEnd; ++i) writesOf(m_.effectLists[i], out);
    for (uint32_t i = n.elseBegin; i < n.elseEnd; ++i) writesOf(m_.effectLists[i], out);
  }

  void effectReads(uint32_t id, std::set<AttrId>& out) const {
    const EffectNode& n = m_.effects[id];
    for (uint32_t e : {n.object, n.value, n.condition})
      if (e != kNone) reads(e, out);
    for (uint32_t i = n.thenBegin; i < n.thenEnd; ++i) effectReads(m_.effectLists[i], out);
    for (uint32_t i = n.elseBegin; i < n.elseEnd; ++i) effectReads(m_.effectLists[i], out);
  }

  std::string attrList(const std::set<AttrId>& s) const {
    std::string out;
    for (AttrId a : s) out += (out.empty() ? "'" : ", '") + m_.attributes[a].name + "'";
    return out;
  }

  // Splits the effects on their IF conditions (evaluated, as every HDDL condition, in the
  // state before the action: checked by refusing reads of attributes written earlier).
  void expand(std::vector<uint32_t> work, size_t i, Variant cur, std::set<AttrId> written, Ctx& c,
              std::vector<Variant>& out, bool& failed) {
    for (; i < work.size() && !failed; ++i) {
      uint32_t id = work[i];
      const EffectNode& n = m_.effects[id];
      std::set<AttrId> r, bad;
      if (n.op == EffOp::If || n.op == EffOp::Forall) {
        if (n.condition != kNone) reads(n.condition, r);
        if (n.op == EffOp::Forall) effectReads(id, r);
      } else {
        effectReads(id, r);
      }
      for (AttrId a : r)
        if (written.count(a)) bad.insert(a);
      if (n.op != EffOp::If && !(n.op == EffOp::Forall && removesOwnFilter(n))) {
        // Only IF conditions see set and bool changes through the overlay.
        for (const auto& w : cur.overlay)
          if (r.count(w.attr)) bad.insert(w.attr);
      }
      if (!bad.empty()) {
        sink_.error(n.loc, "this effect reads " + attrList(bad) +
                               " after an earlier effect of the action changed it; HDDL "
                               "evaluates every effect in the state before the action, so "
                               "it cannot be exported");
        failed = true;
        return;
      }
      if (n.op == EffOp::Call) {
        sink_.error(n.loc, "a function call in effects cannot be exported");
        failed = true;
        return;
      }
      if (n.op == EffOp::If) {
        overlay_ = &cur.overlay;
        std::string f = cond(n.condition, c);
        overlay_ = nullptr;
        for (int branch = 0; branch < 2; ++branch) {
          std::vector<uint32_t> next;
          uint32_t b = branch == 0 ? n.thenBegin : n.elseBegin;
          uint32_t e = branch == 0 ? n.thenEnd : n.elseEnd;
          for (uint32_t k = b; k < e; ++k) next.push_back(m_.effectLists[k]);
          next.insert(next.end(), work.begin() + static_cast<long>(i) + 1, work.end());
          Variant v = cur;
          v.conds.push_back(branch == 0 ? f : negate(f));
          expand(next, 0, v, written, c, out, failed);
        }
        return;
      }
      cur.effects.push_back(id);
      const AttributeInfo* a = n.attr == kNone ? nullptr : &m_.attributes[n.attr];
      if ((n.op == EffOp::Add || n.op == EffOp::Remove) && a) {
        cur.overlay.push_back({n.op == EffOp::Add ? Overlay::Add : Overlay::Remove, n.attr,
                               term(n.object, c, cur.extras), term(n.value, c, cur.extras)});
      } else if (n.op == EffOp::Assign && a && a->valueType.kind == BaseKind::Bool &&
                 ex(n.value).op == Op::Const) {
        cur.overlay.push_back({ex(n.value).imm == 1 ? Overlay::SetTrue : Overlay::SetFalse, n.attr,
                               term(n.object, c, cur.extras), ""});
      } else if (n.op == EffOp::Forall && isClear(n)) {
        const EffectNode& body = m_.effects[m_.effectLists[n.thenBegin]];
        cur.overlay.push_back({Overlay::Clear, body.attr, term(body.object, c, cur.extras), ""});
      } else {
        writesOf(id, written);
      }
    }
    if (failed) return;
    if (out.size() >= kMaxVariants) {
      sink_.error(m_.effects[work.empty() ? 0 : work[0]].loc,
                  "the IF effects of this action give more than " + std::to_string(kMaxVariants) +
                      " combinations (one HDDL action each)");
      failed = true;
      return;
    }
    out.push_back(std::move(cur));
  }

  // `FORALL(T V, {V >> O.s;}, {O.s =>> V;})`: empties O.s.
  bool isClear(const EffectNode& n) const {
    if (n.condition == kNone || n.thenEnd - n.thenBegin != 1) return false;
    uint32_t f = n.condition;
    if (ex(f).op == Op::And && ex(f).b == 1) f = m_.lists[ex(f).a];
    const ExprNode& fc = ex(f);
    const EffectNode& body = m_.effects[m_.effectLists[n.thenBegin]];
    if (fc.op != Op::SetHas || body.op != EffOp::Remove || body.attr != fc.imm) return false;
    if (ex(fc.a).op != Op::Var || ex(fc.a).a != n.slot) return false;
    if (ex(body.value).op != Op::Var || ex(body.value).a != n.slot) return false;
    const ExprNode& o1 = ex(fc.b);
    const ExprNode& o2 = ex(body.object);
    return o1.op == Op::Var && o2.op == Op::Var && o1.a == o2.a && o1.a != n.slot;
  }

  bool sameExpr(uint32_t a, uint32_t b) const {
    const ExprNode& x = ex(a);
    const ExprNode& y = ex(b);
    if (x.op != y.op || x.imm != y.imm) return false;
    if (x.op == Op::Var) return x.a == y.a;
    if (x.op == Op::Const) return true;
    std::vector<uint32_t> kx, ky;
    children(a, kx);
    children(b, ky);
    if (kx.size() != ky.size()) return false;
    for (size_t i = 0; i < kx.size(); ++i)
      if (!sameExpr(kx[i], ky[i])) return false;
    return true;
  }

  // `FORALL(T V, {e >> o.s;}, {o.s =>> e;})`: removes what it tests, no condition needed.
  bool removesOwnFilter(const EffectNode& n) const {
    if (n.condition == kNone || n.thenEnd - n.thenBegin != 1) return false;
    uint32_t f = n.condition;
    if (ex(f).op == Op::And && ex(f).b == 1) f = m_.lists[ex(f).a];
    const ExprNode& fc = ex(f);
    const EffectNode& body = m_.effects[m_.effectLists[n.thenBegin]];
    return fc.op == Op::SetHas && body.op == EffOp::Remove && body.attr == fc.imm &&
           sameExpr(fc.a, body.value) && sameExpr(fc.b, body.object);
  }

  // A term in a FORALL body: variables and constants only.
  std::string plainTerm(uint32_t e, Ctx& c) {
    const ExprNode& n = ex(e);
    if (n.op != Op::Var && n.op != Op::Const) {
      sink_.error(n.loc,
                  "inside a FORALL effect only variables and constants can be exported "
                  "as objects and values");
      return "null";
    }
    Paths none;
    return term(e, c, none);
  }

  // Effects inside a FORALL: adds, removes, bool assignments, IF (as when) and nested FORALL.
  void forallBody(uint32_t b, uint32_t e, Ctx& c, const std::set<AttrId>& actionWrites,
                  std::vector<std::string>& out, Write& w) {
    for (uint32_t k = b; k < e; ++k) {
      uint32_t id = m_.effectLists[k];
      const EffectNode& n = m_.effects[id];
      switch (n.op) {
        case EffOp::Add:
        case EffOp::Remove: {
          std::string obj = plainTerm(n.object, c), val = plainTerm(n.value, c);
          std::string atom = "(" + pred_[n.attr] + " " + obj + " " + val + ")";
          out.push_back(n.op == EffOp::Add ? atom : "(not " + atom + ")");
          (n.op == EffOp::Add ? w.adds : w.dels).insert(n.attr);
          break;
        }
        case EffOp::Assign: {
          const AttributeInfo& a = m_.attributes[n.attr];
          if (a.valueType.kind != BaseKind::Bool || ex(n.value).op != Op::Const) {
            sink_.error(n.loc,
                        "inside a FORALL effect only bool attributes can be assigned "
                        "(with true or false)");
            break;
          }
          std::string atom = "(" + pred_[n.attr] + " " + plainTerm(n.object, c) + ")";
          bool v = ex(n.value).imm == 1;
          out.push_back(v ? atom : "(not " + atom + ")");
          (v ? w.adds : w.dels).insert(n.attr);
          break;
        }
        case EffOp::If:
        case EffOp::Forall: {
          std::set<AttrId> r, bad;
          if (n.condition != kNone) reads(n.condition, r);
          for (AttrId a : r)
            if (actionWrites.count(a)) bad.insert(a);
          if (!bad.empty()) {
            sink_.error(n.loc, "the condition of this effect reads " + attrList(bad) +
                                   ", which the action changes: not exportable (the HDDL "
                                   "reader refuses conditional effects on changed predicates)");
            break;
          }
          std::string f = cond(n.condition, c);
          std::vector<std::string> thenParts, elseParts;
          if (n.op == EffOp::Forall) {
            std::string v = "?q" + std::to_string(n.slot);
            c[n.slot] = v;
            forallBody(n.thenBegin, n.thenEnd, c, actionWrites, thenParts, w);
            std::string body = conj(thenParts);
            out.push_back("(forall (" + v + " - " + type_[n.type] + ") " +
                          (f == "(and)" ? body : "(when " + f + " " + body + ")") + ")");
            break;
          }
          forallBody(n.thenBegin, n.thenEnd, c, actionWrites, thenParts, w);
          forallBody(n.elseBegin, n.elseEnd, c, actionWrites, elseParts, w);
          if (!thenParts.empty()) out.push_back("(when " + f + " " + conj(thenParts) + ")");
          if (!elseParts.empty()) out.push_back("(when " + negate(f) + " " + conj(elseParts) + ")");
          break;
        }
        case EffOp::Call:
          sink_.error(n.loc, "a function call in effects cannot be exported");
      }
    }
  }

  Write topWrite(uint32_t id, Ctx& c, Paths& extras, const std::set<AttrId>& actionWrites) {
    const EffectNode& n = m_.effects[id];
    Write w;
    w.node = id;
    w.attr = n.attr;
    if (n.op == EffOp::Forall) {
      w.simple = false;
      std::string v = "?q" + std::to_string(n.slot);
      c[n.slot] = v;
      if (!isClear(n) && removesOwnFilter(n)) {
        const EffectNode& body = m_.effects[m_.effectLists[n.thenBegin]];
        std::string obj = plainTerm(body.object, c), val = plainTerm(body.value, c);
        w.text = "(forall (" + v + " - " + type_[n.type] + ") (not (" + pred_[body.attr] + " " +
                 obj + " " + val + ")))";
        w.dels.insert(body.attr);
        w.simple = false;
        return w;
      }
      if (isClear(n)) {
        const EffectNode& body = m_.effects[m_.effectLists[n.thenBegin]];
        std::string obj = term(body.object, c, extras);
        w.text = "(forall (" + v + " - " + type_[n.type] + ") (not (" + pred_[body.attr] + " " +
                 obj + " " + v + ")))";
        w.dels.insert(body.attr);
        w.simple = true;
        w.clear = true;
        w.obj = obj;
        return w;
      }
      std::set<AttrId> r, bad;
      if (n.condition != kNone) reads(n.condition, r);
      for (AttrId a : r)
        if (actionWrites.count(a)) bad.insert(a);
      if (!bad.empty()) {
        sink_.error(n.loc, "the filter of this FORALL reads " + attrList(bad) +
                               ", which the action changes: not exportable (the HDDL reader "
                               "refuses conditional effects on changed predicates)");
        return w;
      }
      std::string f = cond(n.condition, c);
      std::vector<std::string> parts;
      forallBody(n.thenBegin, n.thenEnd, c, actionWrites, parts, w);
      std::string body = conj(parts);
      w.text = "(forall (" + v + " - " + type_[n.type] + ") " +
               (f == "(and)" ? body : "(when " + f + " " + body + ")") + ")";
      return w;
    }
    const AttributeInfo& a = m_.attributes[n.attr];
    w.obj = term(n.object, c, extras);
    const std::string& p = pred_[n.attr];
    if (n.op == EffOp::Assign && a.valueType.kind == BaseKind::Bool) {
      if (ex(n.value).op != Op::Const) {
        sink_.error(n.loc,
                    "a bool attribute can only be assigned true or false in an exported "
                    "action");
        return w;
      }
      w.positive = ex(n.value).imm == 1;
      w.val = w.positive ? "true" : "false";
      std::string atom = "(" + p + " " + w.obj + ")";
      w.text = w.positive ? atom : "(not " + atom + ")";
      (w.positive ? w.adds : w.dels).insert(n.attr);
      return w;
    }
    w.val = term(n.value, c, extras);
    std::string atom = "(" + p + " " + w.obj + " " + w.val + ")";
    if (n.op == EffOp::Assign) {
      w.atom = true;
      w.positive = true;
      std::string x = "?hatp_x" + std::to_string(++fresh_);
      w.text = "(forall (" + x + " - object) (not (" + p + " " + w.obj + " " + x + "))) " + atom;
      w.adds.insert(n.attr);
      w.dels.insert(n.attr);
    } else {
      if (w.val == "null") sink_.error(n.loc, "NULL cannot be added to or removed from a set");
      w.positive = n.op == EffOp::Add;
      w.text = w.positive ? atom : "(not " + atom + ")";
      (w.positive ? w.adds : w.dels).insert(n.attr);
    }
    return w;
  }

  // HATP applies effects in order (a later one wins), HDDL deletes before it adds (an add
  // wins). They agree unless an add is followed by a delete of the same fact: drop the add
  // when it is the same fact, accept provably different facts, refuse the rest.
  struct Assume {
    std::set<std::pair<std::string, std::string>> eq, ne;
    std::vector<std::string> conds;
    bool same(const std::string& a, const std::string& b) const {
      return a == b || eq.count({a, b}) || eq.count({b, a});
    }
    bool differ(const std::string& a, const std::string& b) const {
      return (isConstTerm(a) && isConstTerm(b) && a != b) || ne.count({a, b}) || ne.count({b, a});
    }
  };

  // Returns false and the pair of terms to split on when two effects may or may not touch the
  // same fact; errors for what a split cannot decide.
  bool resolveConflicts(std::vector<Write>& ws, const Assume& as,
                        std::pair<std::string, std::string>& split) {
    for (size_t j = 0; j < ws.size(); ++j)
      for (size_t i = 0; i < j; ++i) {
        Write& a = ws[i];
        Write& b = ws[j];
        if (a.dropped) continue;
        bool clash = false;
        for (AttrId x : a.adds)
          if (b.dels.count(x)) clash = true;
        if (!clash) continue;
        const EffectNode& bn = m_.effects[b.node];
        std::string what = "'" + m_.attributes[*a.adds.begin()].name + "'";
        if (!a.simple || !b.simple) {
          sink_.error(bn.loc, "this effect may delete a fact of " + what +
                                  " that an earlier effect adds (HDDL applies deletes before "
                                  "adds): not exportable");
          continue;
        }
        bool sameObj = as.same(a.obj, b.obj);
        bool distinctObj = as.differ(a.obj, b.obj);
        if (!sameObj && !distinctObj) {
          split = {a.obj, b.obj};
          return false;
        }
        if (b.clear) {
          if (sameObj) {
            a.dropped = true;
            continue;
          }
          if (distinctObj) continue;
        } else if (a.clear) {
          continue;  // a clear deletes only: never followed by a delete it would hide
        } else if (a.atom || b.atom) {
          if (sameObj && b.atom) {
            a.dropped = true;
            continue;
          }
          if (distinctObj) continue;
        } else {
          if (distinctObj) continue;
          bool sameVal = as.same(a.val, b.val);
          bool distinctVal = as.differ(a.val, b.val);
          if (!sameVal && !distinctVal) {
            split = {a.val, b.val};
            return false;
          }
          if (sameVal) {
            a.dropped = true;
            continue;
          }
          continue;
        }
        sink_.error(bn.loc, "this effect and an earlier one may change the same fact of " + what +
                                " (" + a.obj + (a.atom ? "" : " " + a.val) + " / " + b.obj +
                                (b.atom ? "" : " " + b.val) +
                                "); HDDL applies deletes before adds, HATP in order: not "
                                "exportable");
      }
    return true;
  }

  void action(uint32_t ai) {
    const ActionSchema& s = m_.actions[ai];
    Ctx c;
    std::vector<std::string> params;
    for (size_t i = 0; i < s.params.size(); ++i) {
      c[static_cast<uint32_t>(i)] = "?" + sanitize(s.params[i].name);
      params.push_back(c[static_cast<uint32_t>(i)] + " - " +
                       typeOf(s.params[i].type, s.loc, "parameter '" + s.params[i].name + "'"));
    }
    std::string pre = cond(s.precondition, c);
    std::optional<double> cost = s.cost == kNone ? std::optional<double>(1.0) : fold(s.cost);
    if (!cost)
      sink_.error(s.cost != kNone ? ex(s.cost).loc : s.loc,
                  "the cost of '" + s.name +
                      "' depends on the arguments or the state: only "
                      "constant costs can be exported");
    else if (*cost < 0 || std::floor(*cost) != *cost)
      sink_.error(s.cost != kNone ? ex(s.cost).loc : s.loc,
                  "the cost of '" + s.name + "' is " + numberText(*cost) +
                      ": only non-negative integer costs can be exported");
    std::vector<uint32_t> work;
    for (uint32_t i = s.effectsBegin; i < s.effectsEnd; ++i) work.push_back(m_.effectLists[i]);
    std::vector<Variant> variants;
    bool failed = false;
    expand(work, 0, {}, {}, c, variants, failed);
    if (failed || variants.empty()) return;
    std::set<AttrId> actionWrites;
    for (uint32_t id : work) writesOf(id, actionWrites);
    bool wrapper = variants.size() > 1;
    struct Out {
      std::string name;
      Paths extras;
      std::string text;
    };
    std::vector<Out> outs;
    // Effects that may touch the same fact split a variant on the equality of their terms.
    struct Final {
      size_t variant;
      Assume as;
      std::vector<Write> ws;
      Paths extras;
    };
    std::vector<Final> finals;
    for (size_t k = 0; k < variants.size() && !failed; ++k) {
      Paths extras = variants[k].extras;
      std::vector<Write> base;
      for (uint32_t id : variants[k].effects) base.push_back(topWrite(id, c, extras, actionWrites));
      std::vector<Assume> work{Assume{}};
      while (!work.empty()) {
        Assume as = work.back();
        work.pop_back();
        std::vector<Write> ws = base;
        std::pair<std::string, std::string> split;
        if (resolveConflicts(ws, as, split)) {
          finals.push_back({k, as, std::move(ws), extras});
        } else {
          Assume e = as, d = as;
          e.eq.insert(split);
          e.conds.push_back("(= " + split.first + " " + split.second + ")");
          d.ne.insert(split);
          d.conds.push_back("(not (= " + split.first + " " + split.second + "))");
          work.push_back(d);
          work.push_back(e);
        }
        if (finals.size() + work.size() > kMaxVariants) {
          sink_.error(s.loc, "the effects of '" + s.name + "' need more than " +
                                 std::to_string(kMaxVariants) +
                                 " HDDL actions (IF branches and possibly equal arguments)");
          failed = true;
          break;
        }
      }
    }
    if (failed) return;
    for (size_t k = 0; k < finals.size(); ++k) {
      Out o;
      o.extras = finals[k].extras;
      std::vector<Write>& ws = finals[k].ws;
      if (!o.extras.vars.empty()) wrapper = true;
      if (finals.size() > 1) wrapper = true;
      o.name = finals.size() > 1 ? unique(s.name + "_" + std::to_string(k + 1)) : s.name;
      std::vector<std::string> ps = params;
      for (const auto& v : o.extras.vars) ps.push_back(v + " - object");
      std::vector<std::string> pres;
      if (pre != "(and)") pres.push_back(pre);
      for (const auto& x : o.extras.conds) pres.push_back(x);
      for (const auto& x : variants[finals[k].variant].conds) pres.push_back(x);
      for (const auto& x : finals[k].as.conds) pres.push_back(x);
      std::vector<std::string> effs;
      for (const auto& w : ws)
        if (!w.dropped && !w.text.empty()) effs.push_back(w.text);
      if (cost) effs.push_back("(increase (total-cost) " + numberText(*cost) + ")");
      std::ostringstream t;
      t << "  (:action " << o.name << "\n    :parameters (" << join(ps) << ")\n"
        << "    :precondition " << conj(pres) << "\n    :effect " << conj(effs) << ")\n\n";
      o.text = t.str();
      outs.push_back(std::move(o));
    }
    for (const auto& o : outs) actions_ << o.text;
    if (!wrapper) {
      actionCall_[ai] = s.name;
      return;
    }
    // Called through a task whose methods bind the extra parameters when the action runs.
    std::string task = unique("do_" + s.name);
    actionCall_[ai] = task;
    std::vector<std::string> head;
    for (size_t i = 0; i < s.params.size(); ++i) head.push_back(c[static_cast<uint32_t>(i)]);
    tasks_ << "  (:task " << task << " :parameters (" << join(params) << "))\n";
    for (size_t k = 0; k < outs.size(); ++k) {
      std::vector<std::string> ps = params, call = head;
      for (const auto& v : outs[k].extras.vars) ps.push_back(v + " - object"), call.push_back(v);
      methods_ << "  (:method " << unique(task + "_" + std::to_string(k + 1))
               << "\n    :parameters (" << join(ps) << ")\n    :task (" << task << " " << join(head)
               << ")\n    :precondition " << conj(outs[k].extras.conds)
               << "\n    :ordered-subtasks (and (" << outs[k].name << " " << join(call)
               << ")))\n\n";
    }
  }

  // ------------------------------------------------------------ methods
  std::string callName(const TaskRef& t) const {
    return t.primitive ? actionCall_[t.id] : compound_[t.id];
  }

  void linearisations(const DecompositionSchema& d, uint64_t done, std::vector<size_t>& cur,
                      std::vector<std::vector<size_t>>& out) const {
    if (out.size() > kMaxLinearisations) return;
    if (cur.size() == d.tasks.size()) {
      out.push_back(cur);
      return;
    }
    for (size_t i = 0; i < d.tasks.size(); ++i) {
      if (done & (uint64_t(1) << i)) continue;
      if ((d.tasks[i].predecessors & done) != d.tasks[i].predecessors) continue;
      cur.push_back(i);
      linearisations(d, done | (uint64_t(1) << i), cur, out);
      cur.pop_back();
    }
  }

  void varSlots(uint32_t e, std::vector<uint32_t>& out) const {
    const ExprNode& n = ex(e);
    if (n.op == Op::Var) {
      if (std::find(out.begin(), out.end(), n.a) == out.end()) out.push_back(n.a);
      return;
    }
    std::vector<uint32_t> kids;
    children(e, kids);
    for (uint32_t k : kids) varSlots(k, out);
  }

  // An argument path's value as a typed method variable bound by the method's precondition.
  std::string pathArg(uint32_t e, Ctx& c, Paths& p, const std::string& type) {
    size_t before = p.vars.size();
    std::string v = term(e, c, p);
    for (size_t i = before; i < p.vars.size(); ++i)
      if (p.vars[i] == v) p.types[i] = type;
    return v;
  }

  void method(uint32_t mi) {
    const MethodSchema& ms = m_.methods[mi];
    uint32_t ct = m_.findCompound(ms.name, static_cast<uint32_t>(ms.params.size()));
    if (ct == kNone) return;
    const std::string& task = compound_[ct];
    Ctx base;
    std::vector<std::string> params, head;
    for (size_t i = 0; i < ms.params.size(); ++i) {
      std::string v = "?" + sanitize(ms.params[i].name);
      base[static_cast<uint32_t>(i)] = v;
      head.push_back(v);
      params.push_back(v + " - " +
                       typeOf(ms.params[i].type, ms.loc, "parameter '" + ms.params[i].name + "'"));
    }
    if (m_.compoundTasks[ct].methods.empty() || m_.compoundTasks[ct].methods[0] == mi)
      tasks_ << "  (:task " << task << " :parameters (" << join(params) << "))\n";
    std::string goal;
    if (ms.goal != kNone) {
      Ctx c = base;
      goal = cond(ms.goal, c);
      methods_ << "  (:method " << unique(task + "_achieved") << "\n    :parameters ("
               << join(params) << ")\n    :task (" << task << " " << join(head)
               << ")\n    :precondition " << goal << "\n    :ordered-subtasks (and))\n\n";
    }
    for (size_t di = 0; di < ms.decompositions.size(); ++di) {
      const DecompositionSchema& d = ms.decompositions[di];
      Ctx c = base;
      std::vector<std::string> ps = params, pres;
      if (!goal.empty()) pres.push_back(negate(goal));
      std::string pre = cond(d.precondition, c);
      if (pre != "(and)") pres.push_back(pre);
      for (const auto& b : d.bindings) {
        std::string v = "?" + sanitize(b.var);
        c[b.slot] = v;
        ps.push_back(v + " - " + type_[b.type]);
        std::string bc = cond(b.condition, c);
        if (bc != "(and)") pres.push_back(bc);
        if (b.kind == BindKind::SelectOnce) {
          // The first candidate in declaration order: no earlier one satisfies the condition.
          before_.insert(b.type);
          std::string y = "?hatp_y" + std::to_string(++fresh_);
          Ctx cy = c;
          cy[b.slot] = y;
          std::string earlier = "(hatp_before_" + type_[b.type] + " " + y + " " + v + ")";
          std::string yc = cond(b.condition, cy);
          pres.push_back("(forall (" + y + " - " + type_[b.type] + ") (not " +
                         (yc == "(and)" ? earlier : "(and " + earlier + " " + yc + ")") + "))");
        }
      }
      std::vector<std::vector<size_t>> orders;
      std::vector<size_t> cur;
      linearisations(d, 0, cur, orders);
      if (orders.size() > kMaxLinearisations) {
        sink_.error(d.loc, "this decomposition has more than " +
                               std::to_string(kMaxLinearisations) +
                               " orders of its subtasks (one HDDL method each)");
        continue;
      }
      std::string baseName = d.name.empty() ? task + "_" + std::to_string(di + 1) : d.name;
      for (size_t li = 0; li < orders.size(); ++li) {
        Paths paths;
        Ctx cl = c;
        std::vector<std::string> subs;
        for (size_t k = 0; k < orders[li].size(); ++k) {
          const TaskRef& t = d.tasks[orders[li][k]];
          std::vector<std::string> args;
          bool dynamic = false;
          for (uint32_t a = 0; a < t.argsCount; ++a) {
            uint32_t e = m_.lists[t.argsBegin + a];
            if (ex(e).op == Op::AtomGet && !isStaticPath(e) && k > 0) dynamic = true;
          }
          std::string call;
          if (!dynamic) {
            for (uint32_t a = 0; a < t.argsCount; ++a) {
              uint32_t e = m_.lists[t.argsBegin + a];
              if (ex(e).op == Op::Const && ex(e).imm == kNull)
                sink_.error(ex(e).loc, "NULL as a task argument cannot be exported");
              args.push_back(ex(e).op == Op::AtomGet
                                 ? pathArg(e, cl, paths, typeOf(ex(e).type, ex(e).loc, "a path"))
                                 : term(e, cl, paths));
            }
            call = "(" + callName(t) + (args.empty() ? "" : " " + join(args)) + ")";
          } else {
            call = argWrapper(t, ms, cl, task);
          }
          subs.push_back("(t" + std::to_string(k) + " " + call + ")");
        }
        std::vector<std::string> mps = ps, mpres = pres;
        for (size_t i = 0; i < paths.vars.size(); ++i)
          mps.push_back(paths.vars[i] + " - " + paths.types[i]);
        for (const auto& x : paths.conds) mpres.push_back(x);
        std::string name =
            unique(orders.size() > 1 ? baseName + "_o" + std::to_string(li + 1) : baseName);
        methods_ << "  (:method " << name << "\n    :parameters (" << join(mps) << ")\n    :task ("
                 << task << (head.empty() ? "" : " " + join(head)) << ")\n    :precondition "
                 << conj(mpres) << "\n    :ordered-subtasks "
                 << (subs.empty() ? "(and)" : "(and " + join(subs) + ")") << ")\n\n";
      }
    }
  }

  // A subtask with arguments read from the state where it starts (not the method's): a task of
  // its own whose one method binds them then.
  std::string argWrapper(const TaskRef& t, const MethodSchema& ms, Ctx& c,
                         const std::string& task) {
    std::vector<uint32_t> slots;
    for (uint32_t a = 0; a < t.argsCount; ++a) varSlots(m_.lists[t.argsBegin + a], slots);
    std::string name = unique(task + "_" + callName(t) + "_args");
    std::vector<std::string> ps, vars;
    for (uint32_t s : slots) {
      vars.push_back(c[s]);
      ValueType vt = s < ms.slotTypes.size() ? ms.slotTypes[s] : ValueType{};
      ps.push_back(c[s] + " - " + typeOf(vt, t.loc, "variable " + c[s]));
    }
    tasks_ << "  (:task " << name << " :parameters (" << join(ps) << "))\n";
    Paths paths;
    std::vector<std::string> args;
    for (uint32_t a = 0; a < t.argsCount; ++a) {
      uint32_t e = m_.lists[t.argsBegin + a];
      args.push_back(ex(e).op == Op::AtomGet
                         ? pathArg(e, c, paths, typeOf(ex(e).type, ex(e).loc, "a path"))
                         : term(e, c, paths));
    }
    std::vector<std::string> mps = ps;
    for (size_t i = 0; i < paths.vars.size(); ++i)
      mps.push_back(paths.vars[i] + " - " + paths.types[i]);
    methods_ << "  (:method " << unique(name + "_m") << "\n    :parameters (" << join(mps)
             << ")\n    :task (" << name << (vars.empty() ? "" : " " + join(vars))
             << ")\n    :precondition " << conj(paths.conds) << "\n    :ordered-subtasks (and (t0 ("
             << callName(t) << (args.empty() ? "" : " " + join(args)) << "))))\n\n";
    return "(" + name + (vars.empty() ? "" : " " + join(vars)) + ")";
  }

  // ------------------------------------------------------------ problem
  std::string initFacts() {
    std::ostringstream o;
    const size_t n = m_.entities.size();
    for (EntityId e = 0; e < n; ++e)
      for (AttrId a = 0; a < m_.attributes.size(); ++a) {
        const AttributeInfo& info = m_.attributes[a];
        if (!m_.isInstance(e, info.owner)) continue;
        const std::string& ename = m_.entities[e].name;
        if (info.isSet) {
          for (Value v : m_.initialSets[size_t(info.storage) * n + e]) {
            auto t = valueName(info.valueType, v);
            if (!t) {
              sink_.error(info.loc, "a set of bool or number values cannot be exported");
              break;
            }
            o << "    (" << pred_[a] << " " << ename << " " << *t << ")\n";
          }
          continue;
        }
        Value v = m_.initialAtoms[m_.atomIndex(a, e)];
        if (info.valueType.kind == BaseKind::Bool) {
          if (v == 1) o << "    (" << pred_[a] << " " << ename << ")\n";
          continue;
        }
        auto t = valueName(info.valueType, v);
        if (!t) {
          sink_.error(info.loc, "a number attribute cannot be exported");
          continue;
        }
        o << "    (" << pred_[a] << " " << ename << " " << *t << ")\n";
      }
    // A path through NULL is NULL, as in HATP.
    for (AttrId a = 0; a < m_.attributes.size(); ++a)
      if (!m_.attributes[a].isSet && m_.attributes[a].valueType.kind != BaseKind::Bool)
        o << "    (" << pred_[a] << " null null)\n";
    return o.str();
  }

  std::string goalNetwork(const Goal& goal) {
    std::vector<std::string> subs;
    for (size_t k = 0; k < goal.size(); ++k) {
      const GoalTask& g = goal[k];
      const std::vector<ParamInfo>* ps = nullptr;
      std::string name;
      if (g.primitive) {
        ps = &m_.actions[g.id].params;
        name = actionCall_[g.id];
      } else {
        const CompoundTask& ct = m_.compoundTasks[g.id];
        if (!ct.methods.empty()) ps = &m_.methods[ct.methods[0]].params;
        name = compound_[g.id];
      }
      std::vector<std::string> args;
      for (size_t i = 0; i < g.args.size(); ++i) {
        ValueType t = ps && i < ps->size() ? (*ps)[i].type : ValueType{};
        auto v = valueName(t, g.args[i]);
        if (!v || *v == "null") {
          sink_.error({}, "goal task " + g.text + ": argument " + std::to_string(i + 1) +
                              " cannot be exported (NULL, bool or number)");
          v = "null";
        }
        args.push_back(*v);
      }
      subs.push_back("(g" + std::to_string(k) + " (" + name +
                     (args.empty() ? "" : " " + join(args)) + "))");
    }
    return subs.empty() ? "(and)" : "(and " + join(subs) + ")";
  }

  std::string domainText(const HddlExportOptions& o) {
    std::ostringstream d;
    d << "; Exported by hatp export --hddl (docs/hddl-export.md)\n(define (domain "
      << sanitize(o.domainName) << ")\n"
      << "  (:requirements :hierarchy :typing :equality :negative-preconditions\n"
      << "    :existential-preconditions :universal-preconditions :conditional-effects\n"
      << "    :method-preconditions :action-costs)\n  (:types\n";
    for (size_t t = 0; t < m_.types.size(); ++t)
      d << "    " << type_[t] << " - "
        << (m_.types[t].parent == kNone ? "object" : type_[m_.types[t].parent]) << "\n";
    d << "    hatp_string hatp_int - object)\n  (:constants\n    null - object\n";
    for (const auto& [id, n] : str_) d << "    " << n << " - hatp_string\n";
    for (const auto& [v, n] : int_) d << "    " << n << " - hatp_int\n";
    for (EntityId e : domainConsts_)
      d << "    " << m_.entities[e].name << " - " << type_[m_.entities[e].type] << "\n";
    d << "  )\n  (:predicates\n";
    for (AttrId a = 0; a < m_.attributes.size(); ++a) {
      const AttributeInfo& info = m_.attributes[a];
      d << "    (" << pred_[a] << " ?e - object"
        << (info.valueType.kind == BaseKind::Bool && !info.isSet ? "" : " ?v - object") << ")\n";
    }
    for (TypeId t : before_) d << "    (hatp_before_" << type_[t] << " ?a ?b - object)\n";
    d << "  )\n  (:functions (total-cost) - number)\n\n"
      << tasks_.str() << "\n"
      << methods_.str() << actions_.str() << ")\n";
    return d.str();
  }

  std::string problemText(const HddlExportOptions& o, const std::string& init,
                          const std::string& htn) {
    std::ostringstream p;
    p << "; Exported by hatp export --hddl (docs/hddl-export.md)\n(define (problem "
      << sanitize(o.problemName) << ")\n  (:domain " << sanitize(o.domainName)
      << ")\n  (:objects\n";
    for (EntityId e = 0; e < m_.entities.size(); ++e)
      if (!domainConsts_.count(e))
        p << "    " << m_.entities[e].name << " - " << type_[m_.entities[e].type] << "\n";
    p << "  )\n  (:htn :ordered-subtasks " << htn << ")\n  (:init\n" << init;
    for (TypeId t : before_) {
      const auto& ms = m_.types[t].members;
      for (size_t i = 0; i < ms.size(); ++i)
        for (size_t j = i + 1; j < ms.size(); ++j)
          p << "    (hatp_before_" << type_[t] << " " << m_.entities[ms[i]].name << " "
            << m_.entities[ms[j]].name << ")\n";
    }
    p << "    (= (total-cost) 0)\n  )\n  (:metric minimize (total-cost)))\n";
    return p.str();
  }
};

}  // namespace

HddlExport exportHddl(const Model& model, const Goal& goal, const HddlExportOptions& options) {
  Exporter x(model);
  return x.run(goal, options);
}

}  // namespace hatp
