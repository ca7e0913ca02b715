// The `observability` and `beliefs` blocks: the planner's parser keeps their bodies as byte
// ranges; this file lexes and compiles them against the compiled Model. The grammar is small
// (names, attribute references, literals), so a dedicated lexer keeps the planner's own parser
// free of belief-specific syntax.
#include "hatp/beliefs/belief_model.hpp"

#include <algorithm>
#include <bit>
#include <cctype>
#include <optional>
#include <string>
#include <string_view>

namespace hatp::beliefs {
namespace {

enum class Tok { Ident, Int, String, Punct, End };

struct Token {
  Tok kind = Tok::End;
  std::string text;
  int64_t ival = 0;
  SourceLoc loc;
};

class Lexer {
 public:
  Lexer(std::string_view text, uint32_t begin, uint32_t end, uint32_t file)
      : text_(text.substr(0, std::min<size_t>(end, text.size()))), pos_(begin) {
    loc_.file = file;
    loc_.line = 1;
    loc_.column = 1;
    for (size_t i = 0; i < pos_ && i < text_.size(); ++i) advanceLoc(text_[i]);
  }

  // Throws Failure on bad input.
  Token next() {
    skipSpace();
    Token t;
    t.loc = loc_;
    if (pos_ >= text_.size()) return t;
    char c = text_[pos_];
    if (std::isalpha(static_cast<unsigned char>(c)) || c == '_') {
      size_t start = pos_;
      while (pos_ < text_.size() &&
             (std::isalnum(static_cast<unsigned char>(text_[pos_])) || text_[pos_] == '_'))
        take();
      t.kind = Tok::Ident;
      t.text = std::string(text_.substr(start, pos_ - start));
      return t;
    }
    if (std::isdigit(static_cast<unsigned char>(c))) {
      size_t start = pos_;
      while (pos_ < text_.size() && std::isdigit(static_cast<unsigned char>(text_[pos_]))) take();
      t.kind = Tok::Int;
      t.text = std::string(text_.substr(start, pos_ - start));
      if (t.text.size() > 18) throw Failure{t.loc, "integer too large"};
      t.ival = std::stoll(t.text);
      return t;
    }
    if (c == '"') {
      take();
      size_t start = pos_;
      while (pos_ < text_.size() && text_[pos_] != '"' && text_[pos_] != '\n') take();
      if (pos_ >= text_.size() || text_[pos_] != '"') throw Failure{t.loc, "unterminated string"};
      t.kind = Tok::String;
      t.text = std::string(text_.substr(start, pos_ - start));
      take();
      return t;
    }
    for (std::string_view op : {"<<=", "=>>"}) {
      if (text_.substr(pos_, op.size()) == op) {
        for (size_t i = 0; i < op.size(); ++i) take();
        t.kind = Tok::Punct;
        t.text = std::string(op);
        return t;
      }
    }
    if (std::string_view("{}();,.=-").find(c) != std::string_view::npos) {
      take();
      t.kind = Tok::Punct;
      t.text = std::string(1, c);
      return t;
    }
    throw Failure{t.loc, std::string("unexpected character '") +
                             (std::isprint(static_cast<unsigned char>(c)) ? std::string(1, c)
                                                                          : std::string("?")) +
                             "'"};
  }

  struct Failure {
    SourceLoc loc;
    std::string message;
  };

 private:
  void advanceLoc(char c) {
    if (c == '\n') {
      ++loc_.line;
      loc_.column = 1;
    } else {
      ++loc_.column;
    }
  }
  void take() { advanceLoc(text_[pos_++]); }
  void skipSpace() {
    while (pos_ < text_.size()) {
      char c = text_[pos_];
      if (std::isspace(static_cast<unsigned char>(c))) {
        take();
      } else if (text_.substr(pos_, 2) == "//") {
        while (pos_ < text_.size() && text_[pos_] != '\n') take();
      } else if (text_.substr(pos_, 2) == "/*") {
        SourceLoc at = loc_;
        take();
        take();
        while (pos_ < text_.size() && text_.substr(pos_, 2) != "*/") take();
        if (pos_ >= text_.size()) throw Failure{at, "unterminated comment"};
        take();
        take();
      } else {
        return;
      }
    }
  }

  std::string_view text_;
  size_t pos_;
  SourceLoc loc_;
};

using Failure = Lexer::Failure;

class Compiler {
 public:
  Compiler(const Model& m, BeliefModel& out, DiagnosticSink& sink)
      : m_(m), out_(out), sink_(sink) {}

  void run() {
    out_.model = &m_;
    out_.agentIndex.assign(m_.entities.size(), -1);
    out_.observableByAttr.assign(m_.attributes.size(), {});
    out_.informByAction.assign(m_.actions.size(), -1);
    const ast::ExtensionBlock* firstBeliefs = nullptr;
    SourceLoc firstObservability;
    for (const auto& b : m_.extensions) {
      if (b.keyword != "observability") continue;
      if (!out_.declared) firstObservability = b.loc;
      out_.declared = true;
      block(b, [this] { observabilityItem(); });
    }
    for (const auto& b : m_.extensions)
      if (b.keyword == "beliefs" && !firstBeliefs) firstBeliefs = &b;
    if (!out_.declared) {
      if (firstBeliefs)
        sink_.error(firstBeliefs->loc, "a 'beliefs' block needs an 'observability' block");
      return;
    }
    if (!agentsDeclared_) {
      for (EntityId h : m_.humans) addAgent(h);
      if (out_.agents.empty())
        sink_.error(firstObservability,
                    "no agent has a belief state: name them with 'agents { ... };' in the "
                    "observability block, or declare humans in a socialRules block");
    }
    for (const auto& b : m_.extensions)
      if (b.keyword == "beliefs") block(b, [this] { beliefsItem(); });
  }

 private:
  // ------------------------------------------------------------ token stream
  template <class Item>
  void block(const ast::ExtensionBlock& b, Item item) {
    if (b.file >= m_.sources.texts.size()) return;
    const std::string& text = m_.sources.texts[b.file];
    if (b.begin > b.end || b.end > text.size()) return;
    lex_.emplace(text, b.begin, b.end, b.file);
    cur_ = Token{};
    try {
      advance();
    } catch (const Failure& f) {
      sink_.error(f.loc, f.message);
      return;
    }
    depth_ = 0;
    while (true) {
      try {
        if (cur_.kind == Tok::End) break;
        itemDepth_ = depth_;
        item();
      } catch (const Failure& f) {
        sink_.error(f.loc, f.message);
        if (!recover()) break;
      }
    }
  }

  // Skips to the end of the failed item: past its next ';' at the item's brace level, or
  // past the '}' closing the braces it opened.
  bool recover() {
    try {
      while (cur_.kind != Tok::End) {
        if (isPunct(";") && depth_ == itemDepth_) {
          advance();
          return true;
        }
        if (isPunct("}")) {
          bool stray = depth_ == itemDepth_;
          advance();
          if (stray) return true;
          if (depth_ == itemDepth_) {
            acceptPunct(";");
            return true;
          }
          continue;
        }
        advance();
      }
    } catch (const Failure& f) {
      sink_.error(f.loc, f.message);
    }
    return false;
  }

  void advance() {
    if (isPunct("{")) ++depth_;
    if (isPunct("}")) --depth_;
    cur_ = lex_->next();
  }
  bool isPunct(std::string_view p) const { return cur_.kind == Tok::Punct && cur_.text == p; }
  bool isIdent(std::string_view w) const { return cur_.kind == Tok::Ident && cur_.text == w; }
  bool acceptPunct(std::string_view p) {
    if (!isPunct(p)) return false;
    advance();
    return true;
  }
  static std::string describe(const Token& t) {
    switch (t.kind) {
      case Tok::End:
        return "the end of the block";
      case Tok::String:
        return "\"" + t.text + "\"";
      default:
        return "'" + t.text + "'";
    }
  }
  Token expectPunct(std::string_view p, std::string_view where = {}) {
    if (!isPunct(p))
      throw Failure{cur_.loc, "expected '" + std::string(p) + "'" +
                                  (where.empty() ? "" : " " + std::string(where)) + ", found " +
                                  describe(cur_)};
    Token t = cur_;
    advance();
    return t;
  }
  Token expectIdent(std::string_view what) {
    if (cur_.kind != Tok::Ident)
      throw Failure{cur_.loc, "expected " + std::string(what) + ", found " + describe(cur_)};
    Token t = cur_;
    advance();
    return t;
  }

  // ------------------------------------------------------------ names
  bool isSubtype(TypeId t, TypeId ancestor) const {
    for (; t != kNone; t = m_.types[t].parent)
      if (t == ancestor) return true;
    return false;
  }

  struct AttrRef {
    TypeId type = kNone;      // the type named, or the entity's type
    EntityId entity = kNone;  // when an entity was named
    AttrId attr = kNone;
    SourceLoc loc;
  };

  // `Type.attr`, or `Entity.attr` when entities are allowed.
  AttrRef attrRef(bool allowEntity) {
    AttrRef r;
    Token owner = expectIdent(allowEntity ? "an entity or type name" : "a type name");
    r.loc = owner.loc;
    expectPunct(".", "between the type and the attribute");
    Token attr = expectIdent("an attribute name");
    r.type = m_.findType(owner.text);
    if (r.type == kNone && allowEntity) {
      r.entity = m_.findEntity(owner.text);
      if (r.entity != kNone) r.type = m_.entities[r.entity].type;
    }
    if (r.type == kNone)
      throw Failure{owner.loc, "unknown " + std::string(allowEntity ? "entity or type" : "type") +
                                   " '" + owner.text + "'"};
    r.attr = m_.findAttribute(r.type, attr.text);
    if (r.attr == kNone)
      throw Failure{attr.loc,
                    "'" + m_.types[r.type].name + "' has no attribute '" + attr.text + "'"};
    return r;
  }

  // A boolean function of two entities: (Agent, `second`). Returns its id.
  uint32_t predicate(const Token& name, TypeId second, const char* role) {
    for (uint32_t i = 0; i < m_.functions.size(); ++i) {
      const FunctionInfo& f = m_.functions[i];
      if (f.name != name.text) continue;
      if (f.external) {
        int arity = f.external->arity();
        if (arity != -1 && arity != 2)
          throw Failure{name.loc, "function '" + f.name + "' takes " + std::to_string(arity) +
                                      " arguments; " + role + " needs (Agent, " +
                                      m_.types[second].name + ")"};
        return i;
      }
      if (f.anyArity) return i;
      if (f.params.size() != 2)
        throw Failure{name.loc, "function '" + f.name + "' takes " +
                                    std::to_string(f.params.size()) + " parameters; " + role +
                                    " needs (Agent, " + m_.types[second].name + ")"};
      const TypeId want[2] = {m_.agentType, second};
      for (int k = 0; k < 2; ++k) {
        const ValueType& t = f.params[k].type;
        if (t.kind != BaseKind::Entity || !isSubtype(want[k], t.entityType))
          throw Failure{name.loc, "parameter " + std::to_string(k + 1) + " of function '" + f.name +
                                      "' must accept a " + m_.types[want[k]].name + " (" + role +
                                      ")"};
      }
      return i;
    }
    throw Failure{name.loc, "unknown function '" + name.text +
                                "' (define it with 'function' in the domain, or in a plugin)"};
  }

  void addAgent(EntityId e) {
    if (out_.agentIndex[e] >= 0) return;
    if (out_.agents.size() == 64) throw Failure{cur_.loc, "at most 64 agents can have beliefs"};
    out_.agentIndex[e] = static_cast<int32_t>(out_.agents.size());
    out_.agents.push_back(e);
  }

  // ------------------------------------------------------------ observability
  void observabilityItem() {
    Token kw = expectIdent("'agents', 'copresence', 'observable', 'inferable' or 'inform'");
    if (kw.text == "agents") {
      agentsDeclared_ = true;
      expectPunct("{", "after 'agents'");
      while (!acceptPunct("}")) {
        Token n = expectIdent("an agent, an agent type or 'humans'");
        if (n.text == "humans") {
          if (m_.humans.empty())
            throw Failure{n.loc, "'humans' names no agent: the domain declares no humans"};
          for (EntityId h : m_.humans) addAgent(h);
        } else if (TypeId t = m_.findType(n.text); t != kNone) {
          if (!m_.types[t].isAgent) throw Failure{n.loc, "'" + n.text + "' is not an agent type"};
          for (EntityId e : m_.types[t].members) addAgent(e);
        } else if (EntityId e = m_.findEntity(n.text); e != kNone) {
          if (!m_.isAgent(e)) throw Failure{n.loc, "'" + n.text + "' is not an agent"};
          addAgent(e);
        } else {
          throw Failure{n.loc, "unknown agent or type '" + n.text + "'"};
        }
        if (!acceptPunct(";")) acceptPunct(",");
      }
    } else if (kw.text == "copresence") {
      Token f = expectIdent("a function name");
      if (out_.copresence != kNone) throw Failure{kw.loc, "copresence is declared twice"};
      out_.copresence = predicate(f, m_.agentType, "copresence");
    } else if (kw.text == "observable" || kw.text == "inferable") {
      bool inferable = kw.text == "inferable";
      std::vector<AttrRef> refs{attrRef(false)};
      while (acceptPunct(",")) refs.push_back(attrRef(false));
      uint32_t pred = kNone;
      Token ifTok = cur_;
      if (isIdent("if")) {
        advance();
        Token f = expectIdent("a function name");
        for (const AttrRef& r : refs) {
          uint32_t p = predicate(f, r.type,
                                 inferable ? "an inferable attribute" : "an observable attribute");
          pred = p;
        }
      } else if (inferable) {
        throw Failure{cur_.loc,
                      "expected 'if' and a function (Agent, Entity) saying which "
                      "entities an agent can assess, found " +
                          describe(cur_)};
      }
      for (const AttrRef& r : refs) {
        if (m_.attributes[r.attr].isStatic)
          sink_.warning(r.loc, "'" + m_.attributes[r.attr].name +
                                   "' is static: it never changes, every agent knows it");
        ObservationRule rule{r.attr, r.type, pred, r.loc};
        if (inferable) {
          out_.inferable.push_back(rule);
        } else {
          out_.observableByAttr[r.attr].push_back(static_cast<uint32_t>(out_.observable.size()));
          out_.observable.push_back(rule);
        }
      }
    } else if (kw.text == "inform") {
      informItem(kw);
      return;  // ends with '}' and an optional ';'
    } else {
      throw Failure{kw.loc,
                    "expected 'agents', 'copresence', 'observable', 'inferable' or "
                    "'inform', found '" +
                        kw.text + "'"};
    }
    expectPunct(";", ("after '" + kw.text + "'").c_str());
  }

  void informItem(const Token& kw) {
    Token name = expectIdent("an action name");
    uint32_t action = m_.findAction(name.text);
    if (action == kNone) throw Failure{name.loc, "unknown action '" + name.text + "'"};
    const ActionSchema& a = m_.actions[action];
    if (a.params.size() != 3 || a.agentParams.size() < 2 || a.agentParams[0] != 0 ||
        a.agentParams[1] != 1)
      throw Failure{name.loc, "an inform action takes (Agent speaker, Agent listener, subject); '" +
                                  a.name + "' does not"};
    if (out_.informByAction[action] >= 0)
      throw Failure{name.loc, "action '" + a.name + "' is declared as inform twice"};
    InformSpec spec;
    spec.action = action;
    spec.loc = kw.loc;
    const ValueType& subject = a.params[2].type;
    expectPunct("{", "after the action name");
    while (!acceptPunct("}")) {
      AttrRef r = attrRef(false);
      if (subject.kind != BaseKind::Entity ||
          !(isSubtype(r.type, subject.entityType) || isSubtype(subject.entityType, r.type)))
        throw Failure{r.loc, "'" + m_.types[r.type].name + "' is not the type of the subject of '" +
                                 a.name + "' (" + a.params[2].name + ")"};
      spec.attrs.push_back(r.attr);
      if (!acceptPunct(";")) acceptPunct(",");
    }
    if (spec.attrs.empty()) throw Failure{kw.loc, "an inform declaration names what it tells"};
    std::sort(spec.attrs.begin(), spec.attrs.end());
    spec.attrs.erase(std::unique(spec.attrs.begin(), spec.attrs.end()), spec.attrs.end());
    out_.informByAction[action] = static_cast<int32_t>(out_.informs.size());
    out_.informs.push_back(std::move(spec));
    acceptPunct(";");
  }

  // ------------------------------------------------------------ beliefs
  void beliefsItem() {
    Token who = expectIdent("a tracked agent or agent type");
    std::vector<uint32_t> agents;
    if (EntityId e = m_.findEntity(who.text); e != kNone) {
      if (out_.agentIndex[e] < 0)
        throw Failure{who.loc, "'" + who.text +
                                   "' has no belief state (see 'agents' in the "
                                   "observability block)"};
      agents.push_back(static_cast<uint32_t>(out_.agentIndex[e]));
    } else if (TypeId t = m_.findType(who.text); t != kNone) {
      for (EntityId m : m_.types[t].members)
        if (out_.agentIndex[m] >= 0) agents.push_back(static_cast<uint32_t>(out_.agentIndex[m]));
      if (agents.empty())
        throw Failure{who.loc, "no agent of type '" + who.text + "' has a belief state"};
    } else {
      throw Failure{who.loc, "unknown agent '" + who.text + "'"};
    }
    expectPunct("{", "after the agent");
    while (!acceptPunct("}")) {
      int level = depth_;
      try {
        beliefFact(agents);
      } catch (const Failure& f) {
        sink_.error(f.loc, f.message);
        // Resynchronise inside the agent's block: past the fact's ';'.
        while (cur_.kind != Tok::End && !(depth_ == level && (isPunct(";") || isPunct("}"))))
          advance();
        acceptPunct(";");
      }
    }
    acceptPunct(";");
  }

  std::vector<EntityId> targets(const AttrRef& r) const {
    if (r.entity != kNone) return {r.entity};
    return m_.types[r.type].members;
  }

  void beliefFact(const std::vector<uint32_t>& agents) {
    if (isIdent("unknown")) {
      advance();
      std::vector<AttrRef> refs{attrRef(true)};
      while (acceptPunct(",")) refs.push_back(attrRef(true));
      expectPunct(";", "after the attributes");
      for (const AttrRef& r : refs)
        for (uint32_t a : agents)
          for (EntityId e : targets(r)) {
            InitialFact f;
            f.agent = a;
            f.attr = r.attr;
            f.entity = e;
            f.kind = InitialFact::Unknown;
            f.loc = r.loc;
            out_.initial.push_back(std::move(f));
          }
      return;
    }
    AttrRef r = attrRef(true);
    const AttributeInfo& info = m_.attributes[r.attr];
    InitialFact f;
    f.attr = r.attr;
    f.loc = r.loc;
    if (acceptPunct("=")) {
      f.kind = InitialFact::Assign;
    } else if (acceptPunct("<<=")) {
      f.kind = InitialFact::Add;
    } else if (acceptPunct("=>>")) {
      f.kind = InitialFact::Remove;
    } else {
      throw Failure{cur_.loc, "expected '=', '<<=' or '=>>', found " + describe(cur_)};
    }
    if ((f.kind != InitialFact::Assign) && !info.isSet)
      throw Failure{r.loc, "'" + info.name + "' is not a set"};
    if (isIdent("unknown")) {
      if (f.kind != InitialFact::Assign)
        throw Failure{cur_.loc,
                      "'unknown' is a whole value: write 'E." + info.name + " = unknown;'"};
      advance();
      f.kind = InitialFact::Unknown;
    } else if (info.isSet && f.kind == InitialFact::Assign) {
      expectPunct("{", "(a set value is written { A, B })");
      while (!acceptPunct("}")) {
        SourceLoc at = cur_.loc;
        f.elements.push_back(value(info.valueType));
        if (f.elements.back() == kNull) throw Failure{at, "a set holds no NULL"};
        if (!isPunct("}")) expectPunct(",", "between the elements");
      }
      std::sort(f.elements.begin(), f.elements.end());
      f.elements.erase(std::unique(f.elements.begin(), f.elements.end()), f.elements.end());
    } else {
      f.value = value(info.valueType);
      if (info.isSet && f.value == kNull) throw Failure{r.loc, "a set holds no NULL"};
    }
    expectPunct(";", "after the belief");
    for (uint32_t a : agents)
      for (EntityId e : targets(r)) {
        InitialFact g = f;
        g.agent = a;
        g.entity = e;
        out_.initial.push_back(std::move(g));
      }
  }

  Value value(const ValueType& type) {
    Token t = cur_;
    bool negative = false;
    if (isPunct("-")) {
      advance();
      negative = true;
      t = cur_;
      if (t.kind != Tok::Int) throw Failure{t.loc, "expected a number after '-'"};
    }
    advance();
    if (t.kind == Tok::Ident && t.text == "NULL") return kNull;
    switch (type.kind) {
      case BaseKind::Int:
        if (t.kind != Tok::Int) throw Failure{t.loc, "expected an integer, found " + describe(t)};
        return negative ? -t.ival : t.ival;
      case BaseKind::Number:
        if (t.kind != Tok::Int) throw Failure{t.loc, "expected a number, found " + describe(t)};
        return std::bit_cast<Value>(static_cast<double>(negative ? -t.ival : t.ival));
      case BaseKind::Bool:
        if (t.kind == Tok::Ident && (t.text == "true" || t.text == "false"))
          return t.text == "true" ? 1 : 0;
        throw Failure{t.loc, "expected true or false, found " + describe(t)};
      case BaseKind::String: {
        if (t.kind != Tok::String) throw Failure{t.loc, "expected a string, found " + describe(t)};
        SymbolId s = m_.findSymbol(t.text);
        if (s == kNone)
          throw Failure{t.loc, "the string \"" + t.text + "\" occurs nowhere in the domain"};
        return s;
      }
      case BaseKind::Entity: {
        if (t.kind != Tok::Ident) throw Failure{t.loc, "expected an entity, found " + describe(t)};
        EntityId e = m_.findEntity(t.text);
        if (e == kNone) throw Failure{t.loc, "unknown entity '" + t.text + "'"};
        if (type.entityType != kNone && !m_.isInstance(e, type.entityType))
          throw Failure{t.loc, "'" + t.text + "' is not a " + m_.types[type.entityType].name};
        return e;
      }
      case BaseKind::Void:
        break;
    }
    throw Failure{t.loc, "this attribute cannot hold a value"};
  }

  const Model& m_;
  BeliefModel& out_;
  DiagnosticSink& sink_;
  std::optional<Lexer> lex_;
  Token cur_;
  bool agentsDeclared_ = false;
  int depth_ = 0, itemDepth_ = 0;  // braces open in the block, at the start of the item
};

}  // namespace

std::shared_ptr<const BeliefModel> compileBeliefModel(const Model& model) {
  auto out = std::make_shared<BeliefModel>();
  DiagnosticSink sink(&model.sources);
  Compiler(model, *out, sink).run();
  sink.throwIfErrors();
  for (const Diagnostic& d : sink.all())
    if (d.severity == Severity::Warning) out->warnings.push_back(d);
  return out;
}

}  // namespace hatp::beliefs
