// Type checking and compilation of the syntax tree into a Model.
#include <algorithm>
#include <bit>
#include <cstdio>
#include <functional>
#include <set>

#include "hatp/model.hpp"
#include "hatp/parser.hpp"

namespace hatp {

namespace {

struct Var {
  std::string name;
  uint32_t slot;
  ValueType type;
};

// The variables visible while compiling one action, decomposition or function body.
struct Scope {
  std::vector<Var> vars;
  uint32_t next = 0;  // next free slot
  uint32_t high = 0;  // frame size so far
  std::vector<std::string>* slotNames = nullptr;
  std::vector<ValueType>* slotTypes = nullptr;

  uint32_t declare(const std::string& name, ValueType type) {
    uint32_t slot = next++;
    high = std::max(high, next);
    vars.push_back({name, slot, type});
    if (slotNames) {
      if (slotNames->size() <= slot) slotNames->resize(slot + 1);
      (*slotNames)[slot] = name;
    }
    if (slotTypes) {
      if (slotTypes->size() <= slot) slotTypes->resize(slot + 1);
      (*slotTypes)[slot] = type;
    }
    return slot;
  }
  const Var* find(const std::string& name) const {
    for (auto it = vars.rbegin(); it != vars.rend(); ++it)
      if (it->name == name) return &*it;
    return nullptr;
  }
};

// An expression result; set references have no node of their own.
struct Compiled {
  uint32_t node = kNone;
  ValueType type;
  bool isNull = false;
  bool isSetRef = false;
  uint32_t object = kNone;  // set reference: object expression
  AttrId attr = kNone;      // set reference: attribute
};

// A literal or an entity name (state files, goals); reports an error and returns NULL
// otherwise. `symbol` maps a string literal to its id (kNone: unknown, an error).
Value literalValue(const Model& m, const ast::Expr& e, ValueType& type, DiagnosticSink& sink,
                   const std::function<SymbolId(const std::string&)>& symbol) {
  switch (e.kind) {
    case ast::Expr::Kind::Int:
      type = ValueType::integer();
      return e.ival;
    case ast::Expr::Kind::Bool:
      type = ValueType::boolean();
      return e.ival;
    case ast::Expr::Kind::Null:
      type = {};
      return kNull;
    case ast::Expr::Kind::String: {
      type = ValueType::string();
      SymbolId id = symbol(e.text);
      if (id == kNone)
        sink.error(e.loc, "string \"" + e.text + "\" does not occur in the domain or state");
      return id == kNone ? kNull : id;
    }
    case ast::Expr::Kind::Name: {
      EntityId id = m.findEntity(e.text);
      if (id == kNone) {
        sink.error(e.loc, "unknown entity '" + e.text + "'");
        type = {};
        return kNull;
      }
      type = ValueType::entity(m.entities[id].type);
      return id;
    }
    default:
      sink.error(e.loc, "expected a value (an entity, a number, a string, true, false or NULL)");
      type = {};
      return kNull;
  }
}

}  // namespace

class ModelBuilder {
 public:
  ModelBuilder(Model& model, const FunctionRegistry& registry, DiagnosticSink& sink)
      : m_(model), registry_(registry), sink_(sink) {}

  void build(ast::Program& program) {
    declareTypes(program);
    declareAttributes(program);
    declareEntities(program);
    m_.finalizeLookups();
    lookupsFinal_ = true;
    initialState(program);
    declareFunctions(program);
    declareTasks(program);
    compileFunctions(program);
    compileActions(program);
    compileMethods(program);
    compileRules(program);
    for (auto& s : program.settings) m_.settings.push_back({s.name, settingText(*s.value)});
    m_.extensions = std::move(program.extensions);
  }

 private:
  // ---------------------------------------------------------------- declarations
  void declareTypes(const ast::Program& p) {
    m_.types.push_back({"Agent", kNone, true, {}, {}});
    m_.agentType = 0;
    m_.typeIndex_["Agent"] = 0;
    for (const auto& t : p.types) {
      if (isBuiltinType(t.name) || m_.typeIndex_.count(t.name)) {
        sink_.error(t.loc, "type '" + t.name + "' is already defined");
        continue;
      }
      m_.typeIndex_[t.name] = static_cast<TypeId>(m_.types.size());
      m_.types.push_back({t.name, kNone, false, {}, t.loc});
    }
    for (const auto& t : p.types) {
      if (t.parent.empty()) continue;
      TypeId id = m_.findType(t.name);
      TypeId parent = m_.findType(t.parent);
      if (id == kNone) continue;
      if (parent == kNone) {
        sink_.error(t.loc, "unknown parent type '" + t.parent + "' for '" + t.name + "'");
        continue;
      }
      m_.types[id].parent = parent;
    }
    // Break cycles and mark agent types.
    for (TypeId t = 0; t < m_.types.size(); ++t) {
      TypeId cur = m_.types[t].parent;
      size_t steps = 0;
      while (cur != kNone && steps++ <= m_.types.size()) {
        if (cur == t) {
          sink_.error(m_.types[t].loc, "type '" + m_.types[t].name + "' derives from itself");
          m_.types[t].parent = kNone;
          break;
        }
        cur = m_.types[cur].parent;
      }
    }
    for (TypeId t = 0; t < m_.types.size(); ++t) m_.types[t].isAgent = isSubtype(t, m_.agentType);
    m_.attrIndex_.resize(m_.types.size());
    // Room for the placeholders of unknown types: references into `types` stay valid.
    m_.types.reserve(m_.types.size() + kMaxPlaceholderTypes);
  }

  // An unknown type name is reported once, where it is first used, and then declared as a
  // placeholder so that its uses (attributes, entities, parameters) compile and say nothing
  // more: one misspelt type gave 55 diagnostics, all but one of them its consequences. The
  // model is never used (the error stands).
  static constexpr size_t kMaxPlaceholderTypes = 64;
  TypeId unknownType(const std::string& name, SourceLoc loc, const std::string& message,
                     const std::string& expected) {
    std::string hint;
    for (const auto& t : m_.types)
      if (nearlySame(t.name, name)) {
        hint = ": did you mean '" + t.name + "'?";
        break;
      }
    sink_.error(loc, message + hint + " (" + expected + "its other uses are not reported)");
    if (m_.types.size() >= m_.types.capacity()) return kNone;
    TypeId id = static_cast<TypeId>(m_.types.size());
    m_.typeIndex_[name] = id;
    m_.types.push_back({name, kNone, false, {}, loc});
    m_.attrIndex_.resize(m_.types.size());
    if (lookupsFinal_) m_.finalizeLookups();
    return id;
  }

  // One edit apart (a letter added, dropped, changed, or two swapped), case aside.
  static bool nearlySame(const std::string& a, const std::string& b) {
    auto lower = [](std::string s) {
      for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      return s;
    };
    std::string x = lower(a), y = lower(b);
    if (x == y) return a != b;
    if (x.size() > y.size()) std::swap(x, y);
    if (y.size() - x.size() > 1) return false;
    size_t i = 0;
    while (i < x.size() && x[i] == y[i]) ++i;
    if (x.size() == y.size())
      return x.compare(i + 1, std::string::npos, y, i + 1, std::string::npos) == 0 ||
             (i + 1 < x.size() && x[i] == y[i + 1] && x[i + 1] == y[i] &&
              x.compare(i + 2, std::string::npos, y, i + 2, std::string::npos) == 0);
    return x.compare(i, std::string::npos, y, i + 1, std::string::npos) == 0;
  }

  static bool isBuiltinType(const std::string& n) {
    return n == "int" || n == "bool" || n == "string" || n == "Agent";
  }

  bool isSubtype(TypeId t, TypeId ancestor) const {
    size_t steps = 0;
    while (t != kNone && steps++ <= m_.types.size()) {
      if (t == ancestor) return true;
      t = m_.types[t].parent;
    }
    return false;
  }

  bool resolveValueType(const std::string& name, SourceLoc loc, ValueType& out) {
    if (name == "int")
      out = ValueType::integer();
    else if (name == "bool")
      out = ValueType::boolean();
    else if (name == "string")
      out = ValueType::string();
    else {
      TypeId t = m_.findType(name);
      if (t == kNone)
        t = unknownType(name, loc, "unknown type '" + name + "'",
                        "expected int, bool, string or a declared entity type; ");
      if (t == kNone) return false;
      out = ValueType::entity(t);
    }
    return true;
  }

  TypeId entityType(const std::string& name, SourceLoc loc) {
    TypeId t = m_.findType(name);
    if (t == kNone) t = unknownType(name, loc, "unknown entity type '" + name + "'", "");
    return t;
  }

  void declareAttributes(const ast::Program& p) {
    for (const auto& a : p.attributes) {
      TypeId owner = entityType(a.owner, a.loc);
      if (owner == kNone) continue;
      ValueType vt;
      if (!resolveValueType(a.typeName, a.loc, vt)) continue;
      if (m_.findAttribute(owner, a.name) != kNone) {
        sink_.error(a.loc, "attribute '" + a.name + "' is already defined for '" + a.owner + "'");
        continue;
      }
      AttributeInfo info;
      info.name = a.name;
      info.owner = owner;
      info.valueType = vt;
      info.isStatic = a.isStatic;
      info.isSet = a.isSet;
      info.derived = a.derived;
      info.storage = a.isSet ? m_.setCount++ : m_.atomCount++;
      info.loc = a.loc;
      m_.attrIndex_[owner][a.name] = static_cast<AttrId>(m_.attributes.size());
      m_.attributes.push_back(std::move(info));
    }
  }

  void declareEntities(const ast::Program& p) {
    for (const auto& e : p.entities) {
      TypeId t = entityType(e.typeName, e.loc);
      if (t == kNone) continue;
      if (m_.entityIndex_.count(e.name)) {
        sink_.error(e.loc, "entity '" + e.name + "' is already defined");
        continue;
      }
      if (m_.typeIndex_.count(e.name) || isBuiltinType(e.name)) {
        sink_.error(e.loc, "entity '" + e.name + "' has the name of a type");
        continue;
      }
      m_.entityIndex_[e.name] = static_cast<EntityId>(m_.entities.size());
      m_.entities.push_back({e.name, t, e.loc});
    }
  }

  // ---------------------------------------------------------------- initial state
  Value defaultValue(const AttributeInfo& a) const {
    if (a.valueType.kind == BaseKind::Int || a.valueType.kind == BaseKind::Bool) return 0;
    return kNull;
  }

  void initialState(const ast::Program& p) {
    size_t n = m_.entities.size();
    m_.initialAtoms.assign(size_t(m_.atomCount) * n, kNull);
    m_.initialSets.assign(size_t(m_.setCount) * n, {});
    for (AttrId a = 0; a < m_.attributes.size(); ++a) {
      const auto& info = m_.attributes[a];
      if (info.isSet) continue;
      for (EntityId e = 0; e < n; ++e) m_.initialAtoms[m_.atomIndex(a, e)] = defaultValue(info);
    }
    for (const auto& f : p.facts) {
      EntityId e = m_.findEntity(f.entity);
      if (e == kNone) {
        sink_.error(f.loc, "unknown entity '" + f.entity + "' (declare it with '" + f.entity +
                               " = new Type;')");
        continue;
      }
      AttrId a = m_.findAttribute(m_.entities[e].type, f.attr);
      if (a == kNone) {
        sink_.error(f.loc, "type '" + m_.types[m_.entities[e].type].name + "' has no attribute '" +
                               f.attr + "'");
        continue;
      }
      const AttributeInfo& info = m_.attributes[a];
      if (f.value->kind == ast::Expr::Kind::SetLit) {
        if (!info.isSet) {
          sink_.error(f.loc, "'" + f.attr + "' is an atom: a set literal needs a set attribute");
          continue;
        }
        auto& s = m_.initialSets[size_t(info.storage) * n + e];
        if (!f.add) s.clear();
        for (const auto& item : f.value->args) addToInitialSet(s, info, *item);
        continue;
      }
      if (info.isSet) {
        auto& s = m_.initialSets[size_t(info.storage) * n + e];
        if (!f.add) {
          // `X.set = v` on a set: a one-element set; `= NULL` empties it.
          s.clear();
          if (f.value->kind == ast::Expr::Kind::Null) continue;
        }
        addToInitialSet(s, info, *f.value);
        continue;
      }
      if (f.add) {
        sink_.error(f.loc, "'" + f.attr + "' is an atom: use '=' (only sets take '<<=')");
        continue;
      }
      ValueType vt;
      Value v = constantValue(*f.value, vt);
      checkAssignable(f.value->loc, info.valueType, vt, f.entity + "." + f.attr);
      m_.initialAtoms[m_.atomIndex(a, e)] = v;
    }
  }

  void addToInitialSet(std::vector<Value>& s, const AttributeInfo& info, const ast::Expr& item) {
    ValueType vt;
    Value v = constantValue(item, vt);
    if (v == kNull) {
      if (item.kind == ast::Expr::Kind::Null) sink_.error(item.loc, "a set cannot contain NULL");
      return;
    }
    checkAssignable(item.loc, info.valueType, vt, "an element of '" + info.name + "'");
    auto it = std::lower_bound(s.begin(), s.end(), v);
    if (it == s.end() || *it != v) s.insert(it, v);
  }

  SymbolId intern(const std::string& text) {
    auto it = m_.symbolIndex_.find(text);
    if (it != m_.symbolIndex_.end()) return it->second;
    SymbolId id = static_cast<SymbolId>(m_.symbols.size());
    m_.symbols.push_back(text);
    m_.symbolIndex_[text] = id;
    return id;
  }

  // A literal or entity name; reports an error and returns NULL otherwise.
  Value constantValue(const ast::Expr& e, ValueType& type) {
    return literalValue(m_, e, type, sink_,
                        [this](const std::string& text) { return intern(text); });
  }

  std::string typeName(ValueType t) const {
    switch (t.kind) {
      case BaseKind::Int:
        return "int";
      case BaseKind::Bool:
        return "bool";
      case BaseKind::String:
        return "string";
      case BaseKind::Number:
        return "number";
      case BaseKind::Entity:
        return t.entityType == kNone ? "entity" : m_.types[t.entityType].name;
      case BaseKind::Void:
        return "NULL";
    }
    return "?";
  }

  bool numeric(ValueType t) const { return t.kind == BaseKind::Int || t.kind == BaseKind::Number; }

  // Is a value of type `from` storable where `to` is expected?
  void checkAssignable(SourceLoc loc, ValueType to, ValueType from, const std::string& what) {
    if (from.kind == BaseKind::Void) {
      if (to.kind == BaseKind::Int || to.kind == BaseKind::Number)
        sink_.error(loc, "NULL is not a number, for " + what);
      return;
    }
    if (to.kind == BaseKind::Number && numeric(from)) return;
    if (to.kind != from.kind) {
      sink_.error(loc, "type mismatch for " + what + ": expected " + typeName(to) + ", found " +
                           typeName(from));
      return;
    }
    if (to.kind == BaseKind::Entity && from.entityType != kNone && to.entityType != kNone &&
        !isSubtype(from.entityType, to.entityType)) {
      sink_.error(loc, "type mismatch for " + what + ": expected " + typeName(to) + ", found " +
                           typeName(from));
    }
  }

  void checkArg(SourceLoc loc, ValueType param, ValueType arg) {
    checkAssignable(loc, param, arg, "this argument");
  }

  // ---------------------------------------------------------------- functions and tasks
  void declareFunctions(const ast::Program& p) {
    std::unordered_map<std::string, SourceLoc> seen;
    for (const auto& f : p.functions) {
      auto it = functionIndex_.find(f.name);
      if (it != functionIndex_.end()) {
        // A binding in a later source (a state file, the command line) overrides an earlier
        // one; twice in one file is a mistake.
        if (functionDecl_[it->second]->loc.file == f.loc.file) {
          sink_.error(f.loc, "function '" + f.name + "' is already defined in this file (line " +
                                 std::to_string(functionDecl_[it->second]->loc.line) + ")");
          continue;
        }
        functionDecl_[it->second] = &f;
        continue;
      }
      functionIndex_[f.name] = static_cast<uint32_t>(m_.functions.size());
      FunctionInfo info;
      info.name = f.name;
      m_.functions.push_back(std::move(info));
      functionDecl_.push_back(&f);
    }
  }

  void declareTasks(const ast::Program& p) {
    for (const auto& a : p.actions) {
      if (m_.actionIndex_.count(a.name)) {
        sink_.error(a.loc, "action '" + a.name + "' is already defined");
        continue;
      }
      m_.actionIndex_[a.name] = static_cast<uint32_t>(m_.actions.size());
      ActionSchema s;
      s.name = a.name;
      s.loc = a.loc;
      for (const auto& param : a.params) {
        ValueType vt;
        if (!resolveValueType(param.typeName, param.loc, vt)) vt = {};
        if (vt.kind == BaseKind::Entity && m_.types[vt.entityType].isAgent)
          s.agentParams.push_back(static_cast<uint32_t>(s.params.size()));
        s.params.push_back({param.name, vt});
      }
      m_.actions.push_back(std::move(s));
      actionDecl_.push_back(&a);
    }
    for (const auto& md : p.methods) {
      if (m_.actionIndex_.count(md.name)) {
        sink_.error(md.loc, "'" + md.name + "' is both an action and a method");
        continue;
      }
      MethodSchema ms;
      ms.name = md.name;
      ms.loc = md.loc;
      for (const auto& param : md.params) {
        ValueType vt;
        if (!resolveValueType(param.typeName, param.loc, vt)) vt = {};
        ms.params.push_back({param.name, vt});
      }
      uint32_t id = static_cast<uint32_t>(m_.methods.size());
      std::string key = md.name + "/" + std::to_string(md.params.size());
      auto it = m_.compoundIndex_.find(key);
      if (it == m_.compoundIndex_.end()) {
        it = m_.compoundIndex_.emplace(key, static_cast<uint32_t>(m_.compoundTasks.size())).first;
        m_.compoundTasks.push_back({md.name, static_cast<uint32_t>(md.params.size()), {}});
      }
      m_.compoundTasks[it->second].methods.push_back(id);
      m_.methods.push_back(std::move(ms));
      methodDecl_.push_back(&md);
    }
  }

  void compileFunctions(const ast::Program&) {
    // External functions resolved while compiling are appended after the declared ones.
    uint32_t declared = static_cast<uint32_t>(functionDecl_.size());
    for (uint32_t i = 0; i < declared; ++i) {
      const ast::FunctionDecl& d = *functionDecl_[i];
      m_.functions[i].loc = d.loc;
      m_.functions[i].anyArity = d.anyArity;
      Scope scope;
      for (const auto& param : d.params) {
        ValueType vt;
        if (!resolveValueType(param.typeName, param.loc, vt)) vt = {};
        m_.functions[i].params.push_back({param.name, vt});
        scope.declare(param.name, vt);
      }
      compilingFunction_ = i;
      Compiled body = value(*d.body, scope);
      compilingFunction_ = kNone;
      m_.functions[i].body = body.node;
      m_.functions[i].frameSize = scope.high;
      m_.functions[i].resultKind =
          body.type.kind == BaseKind::Void ? BaseKind::Int : body.type.kind;
      if (scope.high > 64)
        sink_.error(d.loc, "function '" + d.name + "' uses more than 64 variables");
    }
  }

  // ---------------------------------------------------------------- expressions
  uint32_t node(ExprNode n) {
    m_.exprs.push_back(n);
    return static_cast<uint32_t>(m_.exprs.size() - 1);
  }
  uint32_t constant(Value v, ValueType t, SourceLoc loc) {
    ExprNode n;
    n.op = Op::Const;
    n.imm = v;
    n.type = t;
    n.loc = loc;
    return node(n);
  }
  uint32_t listNode(Op op, const std::vector<uint32_t>& children, SourceLoc loc) {
    if (op == Op::And && children.size() == 1) return children[0];
    ExprNode n;
    n.op = op;
    n.type = ValueType::boolean();
    n.a = static_cast<uint32_t>(m_.lists.size());
    n.b = static_cast<uint32_t>(children.size());
    n.loc = loc;
    m_.lists.insert(m_.lists.end(), children.begin(), children.end());
    return node(n);
  }

  Compiled error(SourceLoc loc, std::string message) {
    sink_.error(loc, std::move(message));
    Compiled c;
    c.node = constant(0, ValueType::integer(), loc);
    c.type = {};
    c.isNull = true;  // suppress follow-on errors
    return c;
  }

  // A value-producing expression (set references are rejected).
  Compiled value(const ast::Expr& e, Scope& scope) {
    Compiled c = expr(e, scope);
    if (c.isSetRef)
      return error(e.loc, "'" + m_.attributes[c.attr].name +
                              "' is a set: use it with '>>', '!>>', size() or a set effect");
    return c;
  }

  // A condition: boolean, or a number tested against zero.
  uint32_t condition(const ast::Expr& e, Scope& scope) {
    Compiled c = value(e, scope);
    if (c.type.kind == BaseKind::Bool || c.isNull) return c.node;
    if (numeric(c.type)) {
      ExprNode n;
      n.op = Op::Ne;
      n.a = c.node;
      n.b = constant(0, ValueType::integer(), e.loc);
      n.type = ValueType::boolean();
      n.loc = e.loc;
      return node(n);
    }
    return error(e.loc, "expected a condition, found a value of type " + typeName(c.type)).node;
  }

  uint32_t block(const ast::Block& b, Scope& scope, SourceLoc loc) {
    std::vector<uint32_t> children;
    for (const auto& c : b) children.push_back(condition(*c, scope));
    if (children.empty()) return constant(1, ValueType::boolean(), loc);
    return listNode(Op::And, children, loc);
  }

  uint32_t optionalBlock(const ast::Block& b, Scope& scope, SourceLoc loc) {
    if (b.empty()) return kNone;
    return block(b, scope, loc);
  }

  Compiled expr(const ast::Expr& e, Scope& scope) {
    using K = ast::Expr::Kind;
    Compiled c;
    switch (e.kind) {
      case K::Int:
        c.type = ValueType::integer();
        c.node = constant(e.ival, c.type, e.loc);
        return c;
      case K::Bool:
        c.type = ValueType::boolean();
        c.node = constant(e.ival, c.type, e.loc);
        return c;
      case K::String:
        c.type = ValueType::string();
        c.node = constant(intern(e.text), c.type, e.loc);
        return c;
      case K::Null:
        c.type = {};
        c.node = constant(kNull, c.type, e.loc);
        return c;
      case K::Name:
        return name(e, scope);
      case K::Attr:
        return attribute(e, scope);
      case K::Call:
        return call(e, scope);
      case K::Unary:
        return unaryOp(e, scope);
      case K::Binary:
        return binaryOp(e, scope);
      case K::Exist:
      case K::Forall:
        return quantifier(e, scope);
      case K::Or: {
        std::vector<uint32_t> alts;
        for (const auto& b : e.blocks) alts.push_back(block(b, scope, e.loc));
        c.type = ValueType::boolean();
        c.node = alts.size() == 1 ? alts[0] : listNode(Op::Or, alts, e.loc);
        return c;
      }
      case K::Not: {
        ExprNode n;
        n.op = Op::Not;
        n.a = block(e.blocks[0], scope, e.loc);
        n.type = ValueType::boolean();
        n.loc = e.loc;
        c.type = n.type;
        c.node = node(n);
        return c;
      }
      case K::SetLit:
        return error(e.loc, "a set literal '{...}' is only allowed in state assignments");
    }
    return error(e.loc, "unsupported expression");
  }

  Compiled name(const ast::Expr& e, Scope& scope) {
    Compiled c;
    if (const Var* v = scope.find(e.text)) {
      ExprNode n;
      n.op = Op::Var;
      n.a = v->slot;
      n.type = v->type;
      n.loc = e.loc;
      c.type = v->type;
      c.node = node(n);
      return c;
    }
    EntityId id = m_.findEntity(e.text);
    if (id != kNone) {
      c.type = ValueType::entity(m_.entities[id].type);
      c.node = constant(id, c.type, e.loc);
      return c;
    }
    if (m_.findType(e.text) != kNone)
      return error(e.loc, "'" + e.text + "' is a type, not a value");
    return error(e.loc, "unknown name '" + e.text + "' (not a variable in scope nor an entity)");
  }

  Compiled attribute(const ast::Expr& e, Scope& scope) {
    Compiled base = value(*e.args[0], scope);
    if (base.isNull) return base;
    if (base.type.kind != BaseKind::Entity || base.type.entityType == kNone)
      return error(e.loc,
                   "'." + e.text + "' needs an entity on its left, found " + typeName(base.type));
    AttrId a = m_.findAttribute(base.type.entityType, e.text);
    if (a == kNone)
      return error(e.loc, "type '" + m_.types[base.type.entityType].name + "' has no attribute '" +
                              e.text + "'");
    const AttributeInfo& info = m_.attributes[a];
    Compiled c;
    if (info.isSet) {
      c.isSetRef = true;
      c.object = base.node;
      c.attr = a;
      c.type = info.valueType;
      return c;
    }
    ExprNode n;
    n.op = Op::AtomGet;
    n.a = base.node;
    n.imm = a;
    n.type = info.valueType;
    n.loc = e.loc;
    c.type = info.valueType;
    c.node = node(n);
    return c;
  }

  Compiled call(const ast::Expr& e, Scope& scope) {
    Compiled c;
    if (e.text == "size") {
      if (e.args.size() != 1)
        return error(e.loc, "size() takes one set attribute, as in size(E.set)");
      Compiled s = expr(*e.args[0], scope);
      if (s.isNull) return s;
      if (!s.isSetRef)
        return error(e.args[0]->loc, "size() needs a set attribute, as in size(E.set)");
      ExprNode n;
      n.op = Op::SetSize;
      n.a = s.object;
      n.imm = s.attr;
      n.type = ValueType::integer();
      n.loc = e.loc;
      c.type = n.type;
      c.node = node(n);
      return c;
    }
    std::vector<uint32_t> args;
    std::vector<ValueType> argTypes;
    for (const auto& a : e.args) {
      Compiled v = value(*a, scope);
      args.push_back(v.node);
      argTypes.push_back(v.type);
    }
    uint32_t fn = resolveFunction(e.text, e.loc);
    if (fn == kNone) return error(e.loc, unknownFunctionMessage(e.text));
    const FunctionInfo& info = m_.functions[fn];
    BaseKind result = BaseKind::Number;
    if (info.external) {
      int arity = info.external->arity();
      if (arity >= 0 && static_cast<size_t>(arity) != args.size())
        return error(e.loc, "function '" + e.text + "' takes " + std::to_string(arity) +
                                " arguments, " + std::to_string(args.size()) + " given");
      result = info.external->resultKind();
    } else {
      const ast::FunctionDecl& d = *functionDecl_[fn];
      if (!d.anyArity) {
        if (d.params.size() != args.size())
          return error(e.loc, "function '" + e.text + "' takes " + std::to_string(d.params.size()) +
                                  " arguments, " + std::to_string(args.size()) + " given");
        for (size_t i = 0; i < args.size() && i < info.params.size(); ++i)
          checkArg(e.args[i]->loc, info.params[i].type, argTypes[i]);
      }
      // In-language functions are compiled in declaration order; a forward reference is typed
      // as a number.
      result = info.body != kNone ? info.resultKind : BaseKind::Number;
      if (fn == compilingFunction_) return error(e.loc, "function '" + e.text + "' calls itself");
    }
    if (args.size() > 64) return error(e.loc, "too many arguments");
    ExprNode n;
    n.op = Op::Call;
    n.imm = fn;
    n.a = static_cast<uint32_t>(m_.lists.size());
    n.b = static_cast<uint32_t>(args.size());
    n.type = {result, kNone};
    n.loc = e.loc;
    m_.lists.insert(m_.lists.end(), args.begin(), args.end());
    c.type = n.type;
    c.node = node(n);
    return c;
  }

  std::string unknownFunctionMessage(const std::string& name) const {
    return "unknown function '" + name + "' (define it with 'function " + name +
           "(...) = ...;', bind it with --function " + name + "=VALUE, or load a plugin)";
  }

  uint32_t resolveFunction(const std::string& name, SourceLoc) {
    auto it = functionIndex_.find(name);
    if (it != functionIndex_.end()) return it->second;
    auto ext = registry_.share(name);
    if (!ext) return kNone;
    uint32_t id = static_cast<uint32_t>(m_.functions.size());
    FunctionInfo info;
    info.name = name;
    info.external = std::move(ext);
    info.resultKind = info.external->resultKind();
    m_.functions.push_back(std::move(info));
    functionDecl_.push_back(nullptr);
    functionIndex_[name] = id;
    return id;
  }

  Compiled unaryOp(const ast::Expr& e, Scope& scope) {
    Compiled c;
    ExprNode n;
    n.loc = e.loc;
    if (e.op == "!") {
      n.op = Op::Not;
      n.a = condition(*e.args[0], scope);
      n.type = ValueType::boolean();
    } else {
      Compiled v = value(*e.args[0], scope);
      if (!v.isNull && !numeric(v.type))
        return error(e.loc, "'-' needs a number, found " + typeName(v.type));
      n.op = Op::Neg;
      n.a = v.node;
      n.type = v.type.kind == BaseKind::Number ? ValueType::number() : ValueType::integer();
    }
    c.type = n.type;
    c.node = node(n);
    return c;
  }

  bool related(TypeId a, TypeId b) const { return isSubtype(a, b) || isSubtype(b, a); }

  Compiled binaryOp(const ast::Expr& e, Scope& scope) {
    const std::string& op = e.op;
    Compiled c;
    ExprNode n;
    n.loc = e.loc;
    if (op == "&&" || op == "||") {
      std::vector<uint32_t> kids{condition(*e.args[0], scope), condition(*e.args[1], scope)};
      c.type = ValueType::boolean();
      c.node = listNode(op == "&&" ? Op::And : Op::Or, kids, e.loc);
      return c;
    }
    if (op == ">>" || op == "!>>") {
      Compiled elem = value(*e.args[0], scope);
      Compiled set = expr(*e.args[1], scope);
      if (set.isNull) return set;
      if (!set.isSetRef)
        return error(e.args[1]->loc,
                     "'" + op + "' needs a set attribute on its right, as in 'X " + op + " E.set'");
      if (!elem.isNull) compareTypes(e.loc, elem.type, set.type, op);
      n.op = Op::SetHas;
      n.a = elem.node;
      n.b = set.object;
      n.imm = set.attr;
      n.type = ValueType::boolean();
      uint32_t has = node(n);
      if (op == "!>>") {
        ExprNode neg;
        neg.op = Op::Not;
        neg.a = has;
        neg.type = ValueType::boolean();
        neg.loc = e.loc;
        has = node(neg);
      }
      c.type = ValueType::boolean();
      c.node = has;
      return c;
    }
    Compiled l = value(*e.args[0], scope);
    Compiled r = value(*e.args[1], scope);
    static const std::pair<const char*, Op> kCmp[] = {{"==", Op::Eq}, {"!=", Op::Ne},
                                                      {"<", Op::Lt},  {"<=", Op::Le},
                                                      {">", Op::Gt},  {">=", Op::Ge}};
    for (auto [text, code] : kCmp) {
      if (op != text) continue;
      if (!l.isNull && !r.isNull) {
        if (code == Op::Eq || code == Op::Ne) {
          compareTypes(e.loc, l.type, r.type, op);
        } else if (!numeric(l.type) || !numeric(r.type)) {
          return error(e.loc, "'" + op + "' compares numbers, found " + typeName(l.type) + " and " +
                                  typeName(r.type));
        }
      }
      n.op = code;
      n.a = l.node;
      n.b = r.node;
      n.type = ValueType::boolean();
      c.type = n.type;
      c.node = node(n);
      return c;
    }
    static const std::pair<const char*, Op> kArith[] = {
        {"+", Op::Add}, {"-", Op::Sub}, {"*", Op::Mul}, {"/", Op::Div}, {"%", Op::Mod}};
    for (auto [text, code] : kArith) {
      if (op != text) continue;
      if (!l.isNull && !r.isNull && (!numeric(l.type) || !numeric(r.type)))
        return error(e.loc, "'" + op + "' needs numbers, found " + typeName(l.type) + " and " +
                                typeName(r.type));
      bool real = l.type.kind == BaseKind::Number || r.type.kind == BaseKind::Number;
      if (real && code == Op::Mod) return error(e.loc, "'%' needs integers");
      n.op = code;
      n.a = l.node;
      n.b = r.node;
      n.type = real ? ValueType::number() : ValueType::integer();
      c.type = n.type;
      c.node = node(n);
      return c;
    }
    return error(e.loc, "unknown operator '" + op + "'");
  }

  // Equality between values: an error when kinds cannot match, a warning for unrelated entities.
  void compareTypes(SourceLoc loc, ValueType a, ValueType b, const std::string& op) {
    if (a.kind == BaseKind::Void || b.kind == BaseKind::Void) {
      if (numeric(a) || numeric(b))
        sink_.warning(loc, "comparing a number with NULL is never true");
      return;
    }
    if (numeric(a) && numeric(b)) return;
    if (a.kind != b.kind) {
      sink_.error(loc, "'" + op + "' between " + typeName(a) + " and " + typeName(b) +
                           " (the types cannot match)");
      return;
    }
    if (a.kind == BaseKind::Entity && a.entityType != kNone && b.entityType != kNone &&
        !related(a.entityType, b.entityType)) {
      sink_.warning(loc, "'" + op + "' compares a " + typeName(a) + " with a " + typeName(b) +
                             ": unrelated types, so they are never equal");
    }
  }

  Compiled quantifier(const ast::Expr& e, Scope& scope) {
    TypeId t = m_.findType(e.typeName);
    if (t == kNone) return error(e.loc, "cannot quantify over unknown type '" + e.typeName + "'");
    size_t mark = scope.vars.size();
    uint32_t slot = scope.declare(e.varName, ValueType::entity(t));
    uint32_t first = block(e.blocks[0], scope, e.loc);
    uint32_t second = block(e.blocks[1], scope, e.loc);
    scope.vars.resize(mark);
    ExprNode n;
    n.loc = e.loc;
    n.a = slot;
    n.imm = t;
    n.type = ValueType::boolean();
    if (e.kind == ast::Expr::Kind::Exist) {
      n.op = Op::Exist;
      n.b = listNode(Op::And, {first, second}, e.loc);
    } else {
      n.op = Op::Forall;
      n.b = first;
      n.c = second;
    }
    Compiled c;
    c.type = n.type;
    c.node = node(n);
    return c;
  }

  // ---------------------------------------------------------------- effects
  uint32_t effectNode(EffectNode e) {
    m_.effects.push_back(e);
    return static_cast<uint32_t>(m_.effects.size() - 1);
  }

  // Compiles a list; returns its range in effectLists.
  std::pair<uint32_t, uint32_t> effectList(const ast::EffectList& list, Scope& scope) {
    std::vector<uint32_t> ids;
    for (const auto& e : list) ids.push_back(effect(e, scope));
    uint32_t begin = static_cast<uint32_t>(m_.effectLists.size());
    m_.effectLists.insert(m_.effectLists.end(), ids.begin(), ids.end());
    return {begin, static_cast<uint32_t>(m_.effectLists.size())};
  }

  uint32_t effect(const ast::Effect& e, Scope& scope) {
    EffectNode n;
    n.loc = e.loc;
    using K = ast::Effect::Kind;
    switch (e.kind) {
      case K::If: {
        n.op = EffOp::If;
        n.condition = block(e.condition, scope, e.loc);
        std::tie(n.thenBegin, n.thenEnd) = effectList(e.thenEffects, scope);
        std::tie(n.elseBegin, n.elseEnd) = effectList(e.elseEffects, scope);
        return effectNode(n);
      }
      case K::Forall: {
        TypeId t = entityType(e.typeName, e.loc);
        n.op = EffOp::Forall;
        n.type = t == kNone ? m_.agentType : t;
        size_t mark = scope.vars.size();
        n.slot = scope.declare(e.varName, ValueType::entity(n.type));
        n.condition = optionalBlock(e.condition, scope, e.loc);
        std::tie(n.thenBegin, n.thenEnd) = effectList(e.thenEffects, scope);
        scope.vars.resize(mark);
        return effectNode(n);
      }
      case K::Call: {
        n.op = EffOp::Call;
        n.value = value(*e.target, scope).node;
        return effectNode(n);
      }
      case K::Assign:
      case K::Add:
      case K::Remove:
        break;
    }
    const ast::Expr& target = *e.target;
    Compiled base = value(*target.args[0], scope);
    n.object = base.node;
    n.value = kNone;
    if (base.isNull) {
      n.op = EffOp::Call;
      n.value = base.node;
      return effectNode(n);
    }
    if (base.type.kind != BaseKind::Entity || base.type.entityType == kNone) {
      sink_.error(target.loc, "the left of an effect must be 'Entity.attribute'");
      n.op = EffOp::Call;
      n.value = base.node;
      return effectNode(n);
    }
    AttrId a = m_.findAttribute(base.type.entityType, target.text);
    if (a == kNone) {
      sink_.error(target.loc, "type '" + m_.types[base.type.entityType].name +
                                  "' has no attribute '" + target.text + "'");
      n.op = EffOp::Call;
      n.value = base.node;
      return effectNode(n);
    }
    const AttributeInfo& info = m_.attributes[a];
    if (info.isStatic)
      sink_.error(target.loc,
                  "'" + target.text + "' is static: effects cannot change it (declare it dynamic)");
    Compiled v = value(*e.value, scope);
    n.attr = a;
    n.value = v.node;
    if (e.kind == K::Assign) {
      if (info.isSet)
        sink_.error(e.loc, "'" + target.text + "' is a set: use '<<=' to add or '=>>' to remove");
      n.op = EffOp::Assign;
    } else {
      if (!info.isSet)
        sink_.error(e.loc,
                    "'" + target.text + "' is an atom: use '=' (only sets take '<<=' and '=>>')");
      n.op = e.kind == K::Add ? EffOp::Add : EffOp::Remove;
    }
    if (!v.isNull) checkAssignable(e.value->loc, info.valueType, v.type, "'" + target.text + "'");
    return effectNode(n);
  }

  // ---------------------------------------------------------------- actions and methods
  void compileActions(const ast::Program&) {
    for (uint32_t i = 0; i < m_.actions.size(); ++i) {
      const ast::ActionDecl& d = *actionDecl_[i];
      ActionSchema& s = m_.actions[i];
      Scope scope;
      declareParams(d.params, s.params, scope);
      s.precondition = optionalBlock(d.preconditions, scope, d.loc);
      std::tie(s.effectsBegin, s.effectsEnd) = effectList(d.effects, scope);
      s.cost = d.cost ? numericExpr(*d.cost, scope, "cost") : kNone;
      s.duration = d.duration ? numericExpr(*d.duration, scope, "duration") : kNone;
      s.frameSize = scope.high;
      collectAccess(s);
    }
  }

  void declareParams(const std::vector<ast::Param>& decl, const std::vector<ParamInfo>& params,
                     Scope& scope) {
    for (size_t i = 0; i < params.size(); ++i) {
      if (scope.find(params[i].name))
        sink_.error(decl[i].loc, "parameter '" + params[i].name + "' is declared twice");
      scope.declare(params[i].name, params[i].type);
    }
  }

  uint32_t numericExpr(const ast::Expr& e, Scope& scope, const char* what) {
    Compiled c = value(e, scope);
    if (!c.isNull && !numeric(c.type))
      return error(e.loc, std::string(what) + " must be a number, found " + typeName(c.type)).node;
    return c.node;
  }

  void collectExpr(uint32_t id, std::set<AttrId>& reads, bool& calls) {
    std::set<uint32_t> visiting;
    collectExpr(id, reads, calls, visiting);
  }

  // `visiting` holds the functions being walked, so that mutual recursion terminates.
  void collectExpr(uint32_t id, std::set<AttrId>& reads, bool& calls,
                   std::set<uint32_t>& visiting) {
    if (id == kNone) return;
    const ExprNode& n = m_.exprs[id];
    switch (n.op) {
      case Op::AtomGet:
        reads.insert(static_cast<AttrId>(n.imm));
        collectExpr(n.a, reads, calls, visiting);
        break;
      case Op::SetHas:
        reads.insert(static_cast<AttrId>(n.imm));
        collectExpr(n.a, reads, calls, visiting);
        collectExpr(n.b, reads, calls, visiting);
        break;
      case Op::SetSize:
        reads.insert(static_cast<AttrId>(n.imm));
        collectExpr(n.a, reads, calls, visiting);
        break;
      case Op::And:
      case Op::Or:
        for (uint32_t i = 0; i < n.b; ++i) collectExpr(m_.lists[n.a + i], reads, calls, visiting);
        break;
      case Op::Call: {
        const FunctionInfo& f = m_.functions[static_cast<uint32_t>(n.imm)];
        if (f.external)
          calls = true;
        else if (f.body != kNone && visiting.insert(static_cast<uint32_t>(n.imm)).second) {
          collectExpr(f.body, reads, calls, visiting);
          visiting.erase(static_cast<uint32_t>(n.imm));
        }
        for (uint32_t i = 0; i < n.b; ++i) collectExpr(m_.lists[n.a + i], reads, calls, visiting);
        break;
      }
      case Op::Const:
      case Op::Var:
        break;
      case Op::Exist:
        collectExpr(n.b, reads, calls, visiting);
        break;
      case Op::Forall:
        collectExpr(n.b, reads, calls, visiting);
        collectExpr(n.c, reads, calls, visiting);
        break;
      case Op::Neg:
      case Op::Not:
        collectExpr(n.a, reads, calls, visiting);
        break;
      default:
        collectExpr(n.a, reads, calls, visiting);
        collectExpr(n.b, reads, calls, visiting);
        break;
    }
  }

  void collectEffects(uint32_t begin, uint32_t end, std::set<AttrId>& reads,
                      std::set<AttrId>& writes, bool& calls) {
    for (uint32_t i = begin; i < end; ++i) {
      const EffectNode& e = m_.effects[m_.effectLists[i]];
      if (e.attr != kNone) writes.insert(e.attr);
      if (e.op == EffOp::Add || e.op == EffOp::Remove) reads.insert(e.attr);
      collectExpr(e.object, reads, calls);
      collectExpr(e.value, reads, calls);
      collectExpr(e.condition, reads, calls);
      collectEffects(e.thenBegin, e.thenEnd, reads, writes, calls);
      collectEffects(e.elseBegin, e.elseEnd, reads, writes, calls);
    }
  }

  void collectAccess(ActionSchema& s) {
    std::set<AttrId> reads, writes;
    bool calls = false;
    collectExpr(s.precondition, reads, calls);
    s.callsPredicates = calls;
    bool ignored = false;
    collectExpr(s.cost, reads, ignored);
    collectExpr(s.duration, reads, ignored);
    collectEffects(s.effectsBegin, s.effectsEnd, reads, writes, ignored);
    s.readAttrs.assign(reads.begin(), reads.end());
    s.writeAttrs.assign(writes.begin(), writes.end());
  }

  void compileMethods(const ast::Program&) {
    for (uint32_t i = 0; i < m_.methods.size(); ++i) {
      const ast::MethodDecl& d = *methodDecl_[i];
      MethodSchema& ms = m_.methods[i];
      Scope params;
      params.slotNames = &ms.slotNames;
      params.slotTypes = &ms.slotTypes;
      declareParams(d.params, ms.params, params);
      if (d.hasGoal) ms.goal = block(d.goal, params, d.loc);
      uint32_t frame = params.high;
      if (d.decompositions.empty() && !d.hasGoal)
        sink_.error(d.loc, "method '" + d.name + "' has no goal and no decomposition");
      for (const auto& dd : d.decompositions) {
        Scope scope = params;
        ms.decompositions.push_back(decomposition(dd, scope));
        frame = std::max(frame, scope.high);
      }
      ms.frameSize = frame;
    }
  }

  DecompositionSchema decomposition(const ast::Decomposition& d, Scope& scope) {
    DecompositionSchema ds;
    ds.loc = d.loc;
    ds.name = d.name;
    ds.precondition = optionalBlock(d.preconditions, scope, d.loc);
    for (const auto& b : d.bindings) {
      BindingSpec spec;
      spec.loc = b.loc;
      spec.var = b.var;
      spec.kind = b.kind == ast::Binding::Kind::Select       ? BindKind::Select
                  : b.kind == ast::Binding::Kind::SelectOnce ? BindKind::SelectOnce
                                                             : BindKind::SelectOrdered;
      spec.type = entityType(b.typeName, b.loc);
      if (spec.type == kNone) continue;
      if (scope.find(b.var))
        sink_.error(b.loc, "variable '" + b.var + "' is already bound in this method");
      spec.slot = scope.declare(b.var, ValueType::entity(spec.type));
      spec.condition = optionalBlock(b.condition, scope, b.loc);
      if (b.relation) {
        spec.relation = numericExpr(*b.relation, scope, "the ordering relation");
        spec.descending = b.descending;
      }
      ds.bindings.push_back(std::move(spec));
    }
    if (d.tasks.size() > 64) {
      sequentialTasks(d, scope, ds);
      return ds;
    }
    std::unordered_map<std::string, uint32_t> labels;
    for (uint32_t i = 0; i < d.tasks.size(); ++i) {
      const auto& t = d.tasks[i];
      if (t.label.empty()) continue;
      if (!labels.emplace(t.label, i).second)
        sink_.error(t.loc, "label '" + t.label + "' is used twice");
    }
    for (uint32_t i = 0; i < d.tasks.size(); ++i) {
      const auto& t = d.tasks[i];
      TaskRef ref = taskRef(t.name, t.args, t.loc, scope);
      // append, not "#" + to_string(): GCC 12 warns wrongly (-Wrestrict) on the latter.
      ref.label = t.label.empty() ? std::string("#").append(std::to_string(i + 1)) : t.label;
      for (const auto& [label, loc] : t.after) {
        auto it = labels.find(label);
        if (it == labels.end()) {
          sink_.error(loc, "no task is labelled '" + label + "' in this decomposition");
        } else if (it->second == i) {
          sink_.error(loc, "task '" + label + "' cannot come after itself");
        } else {
          ref.predecessors |= uint64_t(1) << it->second;
        }
      }
      ds.tasks.push_back(std::move(ref));
      ds.allTasks |= uint64_t(1) << i;
    }
    checkOrdering(ds);
    return ds;
  }

  // A body of more than 64 subtasks (the masks' width) must be totally ordered: its subtasks
  // are stored in their execution order and run one after the other.
  void sequentialTasks(const ast::Decomposition& d, Scope& scope, DecompositionSchema& ds) {
    const size_t n = d.tasks.size();
    std::unordered_map<std::string, uint32_t> labels;
    for (uint32_t i = 0; i < n; ++i)
      if (!d.tasks[i].label.empty() && !labels.emplace(d.tasks[i].label, i).second)
        sink_.error(d.tasks[i].loc, "label '" + d.tasks[i].label + "' is used twice");
    std::vector<std::vector<uint32_t>> successors(n);
    std::vector<uint32_t> waiting(n, 0);
    for (uint32_t i = 0; i < n; ++i)
      for (const auto& [label, loc] : d.tasks[i].after) {
        auto it = labels.find(label);
        if (it == labels.end()) {
          sink_.error(loc, "no task is labelled '" + label + "' in this decomposition");
        } else if (it->second == i) {
          sink_.error(loc, "task '" + label + "' cannot come after itself");
        } else {
          successors[it->second].push_back(i);
          ++waiting[i];
        }
      }
    // The order is total when exactly one subtask is ready at each step.
    std::vector<uint32_t> order, ready;
    for (uint32_t i = 0; i < n; ++i)
      if (waiting[i] == 0) ready.push_back(i);
    while (ready.size() == 1) {
      uint32_t i = ready.back();
      ready.pop_back();
      order.push_back(i);
      for (uint32_t j : successors[i])
        if (--waiting[j] == 0) ready.push_back(j);
    }
    if (order.size() != n) {
      // append, not literal + temporary: GCC 12 warns wrongly (-Wrestrict) on the latter.
      sink_.error(d.loc,
                  std::string("a decomposition of more than 64 subtasks must be totally ordered (")
                      .append(std::to_string(n))
                      .append(" subtasks)"));
      return;
    }
    for (uint32_t i : order) {
      const auto& t = d.tasks[i];
      TaskRef ref = taskRef(t.name, t.args, t.loc, scope);
      ref.label = t.label.empty() ? std::string("#").append(std::to_string(i + 1)) : t.label;
      ds.tasks.push_back(std::move(ref));
    }
    ds.allTasks = n;
    ds.sequential = true;
  }

  void checkOrdering(DecompositionSchema& ds) {
    size_t n = ds.tasks.size();
    std::vector<uint64_t> before(n);
    for (size_t i = 0; i < n; ++i) before[i] = ds.tasks[i].predecessors;
    for (size_t round = 0; round < n; ++round)
      for (size_t i = 0; i < n; ++i)
        for (size_t j = 0; j < n; ++j)
          if (before[i] >> j & 1) before[i] |= before[j];
    for (size_t i = 0; i < n; ++i) {
      if (before[i] >> i & 1) {
        sink_.error(ds.tasks[i].loc, "the ordering constraints form a cycle through task '" +
                                         ds.tasks[i].label + "'");
        for (auto& t : ds.tasks) t.predecessors = 0;
        return;
      }
    }
    for (size_t i = 0; i < n; ++i)
      for (size_t j = i + 1; j < n; ++j)
        if (!(before[i] >> j & 1) && !(before[j] >> i & 1)) ds.totallyOrdered = false;
  }

  TaskRef taskRef(const std::string& name, const std::vector<ast::ExprPtr>& args, SourceLoc loc,
                  Scope& scope) {
    TaskRef ref;
    ref.loc = loc;
    std::vector<uint32_t> nodes;
    std::vector<Compiled> compiled;
    for (const auto& a : args) {
      compiled.push_back(value(*a, scope));
      nodes.push_back(compiled.back().node);
    }
    ref.argsBegin = static_cast<uint32_t>(m_.lists.size());
    ref.argsCount = static_cast<uint32_t>(nodes.size());
    m_.lists.insert(m_.lists.end(), nodes.begin(), nodes.end());
    uint32_t action = m_.findAction(name);
    if (action != kNone) {
      ref.primitive = true;
      ref.id = action;
      const auto& params = m_.actions[action].params;
      if (params.size() != args.size()) {
        sink_.error(loc, "action '" + name + "' takes " + std::to_string(params.size()) +
                             " arguments, " + std::to_string(args.size()) + " given");
        return ref;
      }
      for (size_t i = 0; i < args.size(); ++i)
        if (!compiled[i].isNull) checkArg(args[i]->loc, params[i].type, compiled[i].type);
      return ref;
    }
    uint32_t compound = m_.findCompound(name, static_cast<uint32_t>(args.size()));
    if (compound == kNone) {
      std::string arities;
      for (const auto& ct : m_.compoundTasks)
        if (ct.name == name) arities += (arities.empty() ? "" : " or ") + std::to_string(ct.arity);
      if (!arities.empty())
        sink_.error(loc, "method '" + name + "' takes " + arities + " arguments, " +
                             std::to_string(args.size()) + " given");
      else
        sink_.error(loc, "unknown task '" + name + "' with " + std::to_string(args.size()) +
                             " arguments (no action or method of that name)");
      return ref;
    }
    ref.id = compound;
    // The arguments must suit at least one method of that name.
    const auto& methods = m_.compoundTasks[compound].methods;
    const MethodSchema& first = m_.methods[methods[0]];
    if (methods.size() == 1)
      for (size_t i = 0; i < args.size(); ++i)
        if (!compiled[i].isNull) checkArg(args[i]->loc, first.params[i].type, compiled[i].type);
    return ref;
  }

  // ---------------------------------------------------------------- social rules
  // Adds one name of an agent list: `all`, `humans`, an agent entity or an agent type.
  void addToSelector(AgentSelector& s, const ast::NameRef& n) {
    if (n.name == "all") {
      s.all = true;
      return;
    }
    if (n.name == "humans") {
      s.humans = true;
      usesHumans_ = usesHumans_ ? usesHumans_ : &n;
      return;
    }
    EntityId e = m_.findEntity(n.name);
    if (e != kNone) {
      if (!m_.isAgent(e))
        sink_.error(n.loc,
                    "'" + n.name + "' is not an agent (its type does not derive from Agent)");
      else
        s.entities.push_back(e);
      return;
    }
    TypeId t = m_.findType(n.name);
    if (t != kNone) {
      if (!m_.types[t].isAgent)
        sink_.error(n.loc, "type '" + n.name + "' does not derive from Agent");
      else
        s.types.push_back(t);
      return;
    }
    sink_.error(n.loc, "unknown agent '" + n.name +
                           "' (expected 'humans', 'all', an agent type or an agent entity)");
  }

  AgentSelector agentSelector(const std::vector<ast::NameRef>& names) {
    AgentSelector s;
    for (const auto& n : names) addToSelector(s, n);
    return s;
  }

  void compileRules(const ast::Program& p) {
    std::set<EntityId> humans;
    for (const auto& n : p.humans) {
      if (n.name == "all" || n.name == "humans") {
        sink_.error(n.loc, "'humans { ... }' lists agent types or agent entities");
        continue;
      }
      AgentSelector s;
      addToSelector(s, n);
      humans.insert(s.entities.begin(), s.entities.end());
      for (TypeId t : s.types)
        humans.insert(m_.types[t].members.begin(), m_.types[t].members.end());
    }
    m_.humans.assign(humans.begin(), humans.end());
    std::unordered_map<std::string, SourceLoc> seen;
    for (const auto& d : p.socialRules) {
      auto [it, fresh] = seen.emplace(d.name, d.loc);
      if (!fresh) {
        sink_.error(d.loc, "social rule '" + d.name + "' is already defined (line " +
                               std::to_string(it->second.line) + ")");
        continue;
      }
      m_.socialRules.push_back(socialRule(d));
    }
    if (usesHumans_ && p.humans.empty())
      sink_.warning(usesHumans_->loc,
                    "no agent is declared human: add 'humans { Type; };' to a socialRules block");
  }

  SocialRule socialRule(const ast::SocialRuleDecl& d) {
    using K = ast::SocialRuleDecl::Kind;
    SocialRule r;
    r.name = d.name;
    r.loc = d.loc;
    r.hard = !d.soft;
    r.weight = static_cast<double>(d.penalty);
    r.enabled = !d.off;
    if (d.agents.empty())
      r.agents.all = true;
    else
      r.agents = agentSelector(d.agents);
    const double bound =
        d.boundPercent ? static_cast<double>(d.bound) / 100.0 : static_cast<double>(d.bound);
    switch (d.kind) {
      case K::WastedTime:
        r.kind = SocialRuleKind::WastedTime;
        if (!d.hasBound)
          sink_.error(d.loc,
                      "wastedTime rule '" + d.name +
                          "' needs a bound: 'max 4;' (time units) or 'max 25%;' (of the makespan)");
        r.bound = bound;
        r.boundIsShare = d.boundPercent;
        r.total = d.total;
        if (d.measure.empty() || d.measure == "waiting")
          r.measure = TimeMeasure::Waiting;
        else if (d.measure == "idle")
          r.measure = TimeMeasure::Idle;
        else if (d.measure == "unoccupied")
          r.measure = TimeMeasure::Unoccupied;
        else
          sink_.error(d.measureLoc, "unknown measure '" + d.measure +
                                        "' (expected 'waiting', 'idle' or 'unoccupied')");
        break;
      case K::EffortBalance:
        r.kind = SocialRuleKind::EffortBalance;
        if (!d.hasBound)
          sink_.error(d.loc, "effortBalance rule '" + d.name +
                                 "' needs a tolerance, as in 'tolerance 20%;'");
        r.bound = bound;
        r.boundIsShare = true;
        for (const auto& e : d.effort) effortEntry(e, r);
        for (const auto& sh : d.shares) {
          AgentSelector s;
          addToSelector(s, sh.who);
          r.shares.push_back({std::move(s), static_cast<double>(sh.weight)});
        }
        break;
      case K::Intricacy:
        r.kind = SocialRuleKind::Intricacy;
        if (!d.hasBound)
          sink_.error(d.loc, "intricacy rule '" + d.name + "' needs a bound, as in 'max 2;'");
        r.bound = bound;
        if (d.between.size() == 2) {
          r.pair = true;
          r.between[0] = agentSelector({d.between[0]});
          r.between[1] = agentSelector({d.between[1]});
        }
        if (d.links == "crossStream")
          r.crossStreamOnly = true;
        else if (!d.links.empty() && d.links != "synchronising")
          sink_.error(d.linksLoc, "unknown kind of links '" + d.links +
                                      "' (expected 'synchronising' or 'crossStream')");
        break;
      case K::Sequence:
        r.kind = SocialRuleKind::UndesirableSequence;
        sequencePattern(d, r);
        break;
      case K::State: {
        r.kind = SocialRuleKind::UndesirableState;
        if (!d.hasCondition)
          sink_.error(d.loc, "undesirableState rule '" + d.name + "' needs a 'condition { ... };'");
        Scope scope;
        r.condition = block(d.condition, scope, d.loc);
        r.frameSize = scope.high;
        r.everyStep = d.everyStep;
        break;
      }
    }
    return r;
  }

  // `Pick(A, O, F) = expr;`: the expression sees the action's arguments under the names given
  // (the action's own parameter names when the entry has no parameter list).
  void effortEntry(const ast::EffortEntry& e, SocialRule& r) {
    uint32_t action = m_.findAction(e.action);
    if (action == kNone) {
      sink_.error(e.loc, "unknown action '" + e.action + "' in the effort block");
      return;
    }
    const ActionSchema& a = m_.actions[action];
    if (e.hasParams && e.params.size() != a.params.size()) {
      sink_.error(e.loc, "action '" + e.action + "' takes " + std::to_string(a.params.size()) +
                             " arguments, " + std::to_string(e.params.size()) + " named");
      return;
    }
    if (r.effort.empty()) {
      r.effort.assign(m_.actions.size(), kNone);
      r.effortFrame.assign(m_.actions.size(), 0);
    }
    if (r.effort[action] != kNone) {
      sink_.error(e.loc, "the effort of '" + e.action + "' is already defined in this rule");
      return;
    }
    Scope scope;
    for (size_t i = 0; i < a.params.size(); ++i)
      scope.declare(e.hasParams ? e.params[i].first : a.params[i].name, a.params[i].type);
    r.effort[action] = numericExpr(*e.value, scope, "an effort");
    r.effortFrame[action] = std::max<uint32_t>(scope.high, static_cast<uint32_t>(a.params.size()));
  }

  // Variables: `Type V` declares V (in any step); a bare name is a constant when it names an
  // entity and a variable otherwise; `_` (or `Type _`) matches anything (of that type).
  void sequencePattern(const ast::SocialRuleDecl& d, SocialRule& r) {
    if (d.pattern.size() < 2)
      sink_.error(d.loc, "undesirableSequence rule '" + d.name +
                             "' needs a pattern of at least two actions");
    if (!d.withinAny && d.within < 1)
      sink_.error(d.withinLoc, "'within' needs a distance of at least 1 (1: the next action)");
    r.within = d.withinAny ? -1 : d.within;
    std::unordered_map<std::string, uint32_t> vars;
    for (const auto& step : d.pattern)
      for (const auto& a : step.args) {
        if (a.typeName.empty() || a.name == "_") continue;
        TypeId t = entityType(a.typeName, a.loc);
        if (m_.findEntity(a.name) != kNone) {
          sink_.error(a.loc, "'" + a.name + "' is an entity: it cannot name a pattern variable");
          continue;
        }
        auto it = vars.find(a.name);
        if (it == vars.end()) {
          vars.emplace(a.name, static_cast<uint32_t>(r.vars.size()));
          r.vars.push_back({a.name, t});
        } else if (r.vars[it->second].type != t) {
          sink_.error(a.loc, "pattern variable '" + a.name + "' is declared with two types");
        }
      }
    std::vector<std::vector<bool>> occurs;  // per step, per variable
    for (const auto& step : d.pattern) {
      PatternStepSpec spec;
      spec.loc = step.loc;
      uint32_t action = m_.findAction(step.action);
      if (action == kNone) {
        sink_.error(step.loc, "unknown action '" + step.action +
                                  "' in the pattern (patterns match actions, not methods)");
        continue;
      }
      spec.action = action;
      const auto& params = m_.actions[action].params;
      if (params.size() != step.args.size()) {
        sink_.error(step.loc, "action '" + step.action + "' takes " +
                                  std::to_string(params.size()) + " arguments, " +
                                  std::to_string(step.args.size()) + " given");
        continue;
      }
      for (size_t i = 0; i < step.args.size(); ++i) {
        const ast::PatternArg& a = step.args[i];
        PatternArgSpec arg;
        if (a.literal) {
          ValueType vt;
          arg.kind = PatternArgSpec::Const;
          arg.value = constantValue(*a.literal, vt);
          checkAssignable(a.loc, params[i].type, vt, "this argument");
        } else if (a.name == "_") {
          if (!a.typeName.empty()) {
            arg.kind = PatternArgSpec::Var;
            arg.var = static_cast<uint32_t>(r.vars.size());
            r.vars.push_back({"_", entityType(a.typeName, a.loc)});
          }
        } else if (auto it = vars.find(a.name); it != vars.end()) {
          arg.kind = PatternArgSpec::Var;
          arg.var = it->second;
        } else if (EntityId e = m_.findEntity(a.name); e != kNone) {
          arg.kind = PatternArgSpec::Const;
          arg.value = e;
          checkAssignable(a.loc, params[i].type, ValueType::entity(m_.entities[e].type),
                          "this argument");
        } else {
          arg.kind = PatternArgSpec::Var;
          arg.var = static_cast<uint32_t>(r.vars.size());
          vars.emplace(a.name, arg.var);
          r.vars.push_back({a.name, kNone});
        }
        if (arg.kind == PatternArgSpec::Var) {
          TypeId vt = r.vars[arg.var].type;
          const ValueType& pt = params[i].type;
          if (vt != kNone && (pt.kind != BaseKind::Entity ||
                              (pt.entityType != kNone && !related(vt, pt.entityType))))
            sink_.warning(a.loc, "a " + m_.types[vt].name + " never fits parameter '" +
                                     params[i].name + "' of '" + step.action +
                                     "': this step never matches");
        }
        spec.args.push_back(arg);
      }
      occurs.emplace_back(r.vars.size() + 1, false);
      for (const auto& arg : spec.args)
        if (arg.kind == PatternArgSpec::Var) occurs.back()[arg.var] = true;
      r.steps.push_back(std::move(spec));
    }
    if (!d.withinOn.empty()) {
      auto it = vars.find(d.withinOn);
      if (it == vars.end()) {
        sink_.error(d.withinLoc, "'within ... on " + d.withinOn +
                                     "': no pattern variable is named '" + d.withinOn + "'");
        return;
      }
      for (const auto& o : occurs)
        if (it->second >= o.size() || !o[it->second]) {
          sink_.error(d.withinLoc, "'within ... on " + d.withinOn + "': '" + d.withinOn +
                                       "' must occur in every step of the pattern");
          return;
        }
      r.withinOn = it->second;
    }
  }

  std::string settingText(const ast::Expr& e) {
    switch (e.kind) {
      case ast::Expr::Kind::Int:
        return std::to_string(e.ival);
      case ast::Expr::Kind::String:
        return e.text;
      case ast::Expr::Kind::Bool:
        return e.ival ? "true" : "false";
      case ast::Expr::Kind::Name:
        return e.text;
      default:
        return "";
    }
  }

  Model& m_;
  const FunctionRegistry& registry_;
  DiagnosticSink& sink_;
  bool lookupsFinal_ = false;  // Model::finalizeLookups ran (placeholders run it again)
  std::unordered_map<std::string, uint32_t> functionIndex_;
  std::vector<const ast::FunctionDecl*> functionDecl_;
  std::vector<const ast::ActionDecl*> actionDecl_;
  std::vector<const ast::MethodDecl*> methodDecl_;
  uint32_t compilingFunction_ = kNone;
  const ast::NameRef* usesHumans_ = nullptr;  // the first `humans` in an agent list
};

// ------------------------------------------------------------------ Model lookups

TypeId Model::findType(std::string_view name) const {
  auto it = typeIndex_.find(std::string(name));
  return it == typeIndex_.end() ? kNone : it->second;
}
EntityId Model::findEntity(std::string_view name) const {
  auto it = entityIndex_.find(std::string(name));
  return it == entityIndex_.end() ? kNone : it->second;
}
SymbolId Model::findSymbol(std::string_view text) const {
  auto it = symbolIndex_.find(std::string(text));
  return it == symbolIndex_.end() ? kNone : it->second;
}
AttrId Model::findAttribute(TypeId type, std::string_view name) const {
  size_t steps = 0;
  std::string key(name);
  while (type != kNone && type < attrIndex_.size() && steps++ <= types.size()) {
    auto it = attrIndex_[type].find(key);
    if (it != attrIndex_[type].end()) return it->second;
    type = types[type].parent;
  }
  return kNone;
}
uint32_t Model::findAction(std::string_view name) const {
  auto it = actionIndex_.find(std::string(name));
  return it == actionIndex_.end() ? kNone : it->second;
}
uint32_t Model::findCompound(std::string_view name, uint32_t arity) const {
  auto it = compoundIndex_.find(std::string(name) + "/" + std::to_string(arity));
  return it == compoundIndex_.end() ? kNone : it->second;
}

std::string Model::valueText(ValueType type, Value v) const {
  if (v == kNull) return "NULL";
  switch (type.kind) {
    case BaseKind::Int:
      return std::to_string(v);
    case BaseKind::Bool:
      return v ? "true" : "false";
    case BaseKind::String:
      return v >= 0 && static_cast<size_t>(v) < symbols.size() ? "\"" + symbols[v] + "\"" : "\"?\"";
    case BaseKind::Entity:
      return v >= 0 && static_cast<size_t>(v) < entities.size() ? entities[v].name : "?";
    case BaseKind::Number: {
      double d = std::bit_cast<double>(v);
      char buf[32];
      std::snprintf(buf, sizeof buf, "%g", d);
      return buf;
    }
    case BaseKind::Void:
      return "NULL";
  }
  return "?";
}

bool Model::isHuman(EntityId e) const {
  return std::binary_search(humans.begin(), humans.end(), e);
}

void Model::finalizeLookups() {
  size_t n = entities.size();
  instanceOf_.assign(types.size() * n, false);
  for (auto& t : types) t.members.clear();
  for (EntityId e = 0; e < n; ++e) {
    TypeId t = entities[e].type;
    size_t steps = 0;
    while (t != kNone && steps++ <= types.size()) {
      instanceOf_[t * n + e] = true;
      types[t].members.push_back(e);
      t = types[t].parent;
    }
  }
}

// ------------------------------------------------------------------ entry points

std::shared_ptr<const Model> compileModel(const ModelInput& input,
                                          const FunctionRegistry& registry) {
  auto model = std::make_shared<Model>();
  SourceSet& sources = model->sources;
  DiagnosticSink sink(&sources);
  ast::Program program;
  uint32_t domainFile = sources.add(input.domainName, input.domainText);
  parseDomainText(sources, domainFile, program, sink);
  for (const auto& [name, text] : input.states) {
    uint32_t f = sources.add(name, text);
    parseStateText(sources, f, program, sink);
  }
  for (size_t i = 0; i < input.functionBindings.size(); ++i) {
    uint32_t f = sources.add("--function " + std::to_string(i + 1), input.functionBindings[i]);
    parseFunctionBinding(sources, f, program, sink);
  }
  for (const auto& [name, text] : input.socialRules) {
    uint32_t f = sources.add(name, text);
    parseSocialRulesText(sources, f, program, sink);
  }
  sink.throwIfErrors();
  ModelBuilder builder(*model, registry, sink);
  builder.build(program);
  sink.throwIfErrors();
  for (const auto& d : sink.all())
    if (d.severity == Severity::Warning) model->warnings.push_back(d);
  return model;
}

std::shared_ptr<const Model> compileProgram(ast::Program program, SourceSet sources,
                                            const FunctionRegistry& registry) {
  auto model = std::make_shared<Model>();
  model->sources = std::move(sources);
  DiagnosticSink sink(&model->sources);
  ModelBuilder builder(*model, registry, sink);
  builder.build(program);
  sink.throwIfErrors();
  for (const auto& d : sink.all())
    if (d.severity == Severity::Warning) model->warnings.push_back(d);
  return model;
}

namespace {

// A goal argument: a literal or an entity name. Strings must occur in the model already.
Value goalConstant(const Model& model, const ast::Expr& e, ValueType& type, DiagnosticSink& sink) {
  return literalValue(model, e, type, sink,
                      [&model](const std::string& text) { return model.findSymbol(text); });
}

bool goalArgFits(const Model& model, ValueType param, ValueType arg, Value v) {
  if (arg.kind == BaseKind::Void) return true;
  if (param.kind == BaseKind::Number)
    return arg.kind == BaseKind::Int || arg.kind == BaseKind::Number;
  if (param.kind != arg.kind) return false;
  if (param.kind == BaseKind::Entity)
    return model.isInstance(static_cast<EntityId>(v), param.entityType);
  return true;
}

}  // namespace

Goal compileGoal(const Model& model, std::string_view goalText) {
  SourceSet sources;
  uint32_t f = sources.add("goal", std::string(goalText));
  DiagnosticSink sink(&sources);
  auto calls = parseGoalText(sources, f, sink);
  sink.throwIfErrors();
  Goal goal;
  for (const auto& call : calls) {
    GoalTask task;
    uint32_t arity = static_cast<uint32_t>(call.args.size());
    uint32_t action = model.findAction(call.name);
    uint32_t compound = model.findCompound(call.name, arity);
    const std::vector<ParamInfo>* params = nullptr;
    if (action != kNone) {
      task.primitive = true;
      task.id = action;
      params = &model.actions[action].params;
      if (params->size() != arity) {
        sink.error(call.loc, "action '" + call.name + "' takes " + std::to_string(params->size()) +
                                 " arguments, the goal gives " + std::to_string(arity));
        continue;
      }
    } else if (compound != kNone) {
      task.id = compound;
      const auto& methods = model.compoundTasks[compound].methods;
      if (methods.size() == 1) params = &model.methods[methods[0]].params;
    } else {
      sink.error(call.loc, "unknown task '" + call.name + "' with " + std::to_string(arity) +
                               " arguments (no action or method of that name)");
      continue;
    }
    task.text = call.name + "(";
    for (size_t i = 0; i < call.args.size(); ++i) {
      ValueType type;
      Value v = goalConstant(model, *call.args[i], type, sink);
      if (params && v != kNull && !goalArgFits(model, (*params)[i].type, type, v))
        sink.error(call.args[i]->loc, "argument " + std::to_string(i + 1) + " of '" + call.name +
                                          "' does not fit parameter '" + (*params)[i].name + "'");
      if (i) task.text += ", ";
      task.text += model.valueText(type, v);
      task.args.push_back(v);
    }
    task.text += ")";
    goal.push_back(std::move(task));
  }
  sink.throwIfErrors();
  return goal;
}

}  // namespace hatp
