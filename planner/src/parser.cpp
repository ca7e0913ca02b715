#include "hatp/parser.hpp"

#include <cctype>
#include <charconv>
#include <cstdio>
#include <optional>

namespace hatp {
namespace {

enum class Tok { Ident, Int, String, Punct, End };

struct Token {
  Tok kind = Tok::End;
  std::string text;
  int64_t ival = 0;
  SourceLoc loc;
  uint32_t offset = 0;  // byte offset of the token's first character
};

struct ParseFailure {
  SourceLoc loc;
  std::string message;
};

std::string describe(const Token& t) {
  switch (t.kind) {
    case Tok::Ident:
      return "'" + t.text + "'";
    case Tok::Int:
      return "number " + t.text;
    case Tok::String:
      return "string \"" + t.text + "\"";
    case Tok::Punct:
      return "'" + t.text + "'";
    case Tok::End:
      return "end of input";
  }
  return "?";
}

class Lexer {
 public:
  Lexer(std::string_view text, uint32_t file) : text_(text), file_(file) {}

  Token next() {
    skipSpaceAndComments();
    Token t;
    t.loc = here();
    t.offset = static_cast<uint32_t>(pos_);
    if (pos_ >= text_.size()) return t;
    unsigned char c = static_cast<unsigned char>(text_[pos_]);
    if (std::isalpha(c) || c == '_') {
      size_t start = pos_;
      while (pos_ < text_.size() &&
             (std::isalnum(static_cast<unsigned char>(text_[pos_])) || text_[pos_] == '_'))
        advance();
      t.kind = Tok::Ident;
      t.text = std::string(text_.substr(start, pos_ - start));
      return t;
    }
    if (std::isdigit(c)) {
      size_t start = pos_;
      while (pos_ < text_.size() && std::isdigit(static_cast<unsigned char>(text_[pos_])))
        advance();
      t.kind = Tok::Int;
      t.text = std::string(text_.substr(start, pos_ - start));
      auto [end, ec] = std::from_chars(t.text.data(), t.text.data() + t.text.size(), t.ival);
      if (ec != std::errc() || end != t.text.data() + t.text.size())
        fail(t.loc, "integer literal " + t.text + " is out of range (at most 9223372036854775807)");
      return t;
    }
    if (c == '"') return lexString(t, "\"", 1);
    if (text_.substr(pos_, 2) == "``") return lexString(t, "''", 2);
    if (text_.substr(pos_, 3) == "\xE2\x80\x9C") return lexString(t, "\xE2\x80\x9D", 3);
    static const char* const kPuncts[] = {"<<=", "=>>", "!>>", "==", "!=", "<=", ">=", ">>", "&&",
                                          "||",  "{",   "}",   "(",  ")",  ";",  ",",  ".",  ":",
                                          "=",   "<",   ">",   "+",  "-",  "*",  "/",  "%",  "!"};
    for (const char* p : kPuncts) {
      std::string_view pv(p);
      if (text_.substr(pos_, pv.size()) == pv) {
        for (size_t i = 0; i < pv.size(); ++i) advance();
        t.kind = Tok::Punct;
        t.text = std::string(pv);
        return t;
      }
    }
    char buf[64];
    if (c >= 0x20 && c < 0x7f)
      std::snprintf(buf, sizeof buf, "unexpected character '%c'", c);
    else
      std::snprintf(buf, sizeof buf, "unexpected byte 0x%02X", c);
    fail(t.loc, buf);
  }

  [[noreturn]] static void fail(SourceLoc loc, std::string message) {
    throw ParseFailure{loc, std::move(message)};
  }

 private:
  SourceLoc here() const { return SourceLoc{file_, line_, col_}; }

  void advance() {
    if (text_[pos_] == '\n') {
      ++line_;
      col_ = 1;
    } else if ((static_cast<unsigned char>(text_[pos_]) & 0xC0) != 0x80) {
      ++col_;  // count UTF-8 code points, not bytes
    }
    ++pos_;
  }

  void skipSpaceAndComments() {
    while (pos_ < text_.size()) {
      char c = text_[pos_];
      if (c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v') {
        advance();
      } else if (text_.substr(pos_, 2) == "//") {
        while (pos_ < text_.size() && text_[pos_] != '\n') advance();
      } else if (text_.substr(pos_, 2) == "/*") {
        SourceLoc start = here();
        advance();
        advance();
        while (pos_ < text_.size() && text_.substr(pos_, 2) != "*/") advance();
        if (pos_ >= text_.size()) fail(start, "unterminated comment (expected '*/')");
        advance();
        advance();
      } else if (static_cast<unsigned char>(c) == 0xEF && text_.substr(pos_, 3) == "\xEF\xBB\xBF") {
        pos_ += 3;  // byte order mark
      } else {
        break;
      }
    }
  }

  Token lexString(Token& t, std::string_view close, size_t openLen) {
    for (size_t i = 0; i < openLen; ++i) advance();
    size_t start = pos_;
    while (pos_ < text_.size() && text_.substr(pos_, close.size()) != close) {
      if (text_[pos_] == '\n') fail(t.loc, "unterminated string (expected a closing quote)");
      advance();
    }
    if (pos_ >= text_.size()) fail(t.loc, "unterminated string (expected a closing quote)");
    t.kind = Tok::String;
    t.text = std::string(text_.substr(start, pos_ - start));
    for (size_t i = 0; i < close.size(); ++i) advance();
    return t;
  }

  std::string_view text_;
  uint32_t file_;
  size_t pos_ = 0;
  uint32_t line_ = 1, col_ = 1;
};

// Bounds the depth of syntax trees (nesting and operator chains alike), so that no input can
// exhaust the stack of the recursive compiler or of the tree's destructor.
constexpr int kMaxNesting = 1000;

class Parser {
 public:
  Parser(std::string_view text, uint32_t file) : lex_(text, file), file_(file) {
    cur_ = lex_.next();
    peek_ = lex_.next();
  }

  void domain(ast::Program& out) {
    while (cur_.kind != Tok::End) {
      Token kw = expectIdent("'factdatabase', 'HTN' or 'timePart'");
      OpenGuard block(*this, "'" + kw.text + "'", kw.loc);
      if (kw.text == "factdatabase") {
        expectPunct("{");
        while (!isPunct("}")) factStatement(out, /*inBlock=*/true);
        expectPunct("}");
      } else if (kw.text == "HTN") {
        expectPunct("{");
        while (!isPunct("}")) htnItem(out);
        expectPunct("}");
      } else if (kw.text == "timePart") {
        expectPunct("{");
        while (!isPunct("}")) setting(out);
        expectPunct("}");
      } else if (kw.text == "socialRules") {
        expectPunct("{");
        while (!isPunct("}")) socialRuleItem(out);
        expectPunct("}");
      } else if (kw.text == "observability" || kw.text == "beliefs") {
        extension(out, kw);
      } else {
        fail(kw.loc, "expected 'factdatabase', 'HTN' or 'timePart', found " + describe(kw));
      }
      acceptPunct(";");
    }
  }

  void state(ast::Program& out) {
    while (cur_.kind != Tok::End) {
      if (isIdent("factdatabase") && peek_.kind == Tok::Punct && peek_.text == "{") {
        take();
        take();
        while (!isPunct("}")) factStatement(out, true);
        expectPunct("}");
        acceptPunct(";");
        continue;
      }
      // A problem may say what the agents believe (belief-aware planning, beliefs/).
      if (isIdent("beliefs") && peek_.kind == Tok::Punct && peek_.text == "{") {
        Token kw = take();
        extension(out, kw);
        acceptPunct(";");
        continue;
      }
      factStatement(out, false);
    }
  }

  std::vector<ast::TaskCall> goal() {
    std::vector<ast::TaskCall> tasks;
    while (cur_.kind != Tok::End) {
      ast::TaskCall call;
      call.loc = cur_.loc;
      call.name = expectIdent("a task name").text;
      call.args = callArgs();
      tasks.push_back(std::move(call));
      if (!acceptPunct(";")) break;
    }
    if (cur_.kind != Tok::End)
      fail(cur_.loc, "expected ';' between tasks, found " + describe(cur_));
    if (tasks.empty()) fail(cur_.loc, "expected at least one task, as in 'Task(a, b)'");
    return tasks;
  }

  // The items of a socialRules block, with or without the `socialRules { }` wrapper.
  void socialRulesText(ast::Program& out) {
    while (cur_.kind != Tok::End) {
      if (isIdent("socialRules") && peek_.kind == Tok::Punct && peek_.text == "{") {
        take();
        take();
        while (!isPunct("}")) socialRuleItem(out);
        expectPunct("}");
        acceptPunct(";");
        continue;
      }
      socialRuleItem(out);
    }
  }

  void functionBinding(ast::Program& out) {
    ast::FunctionDecl fn;
    fn.loc = cur_.loc;
    fn.name = expectIdent("a function name").text;
    if (isPunct("(")) {
      fn.params = params();
    } else {
      fn.anyArity = true;
    }
    expectPunct("=");
    fn.body = expr();
    acceptPunct(";");
    if (cur_.kind != Tok::End) fail(cur_.loc, "unexpected " + describe(cur_) + " after the value");
    out.functions.push_back(std::move(fn));
  }

 private:
  // ---- token helpers ----
  Token take() {
    Token t = std::move(cur_);
    cur_ = std::move(peek_);
    peek_ = lex_.next();
    return t;
  }
  bool isPunct(std::string_view p) const { return cur_.kind == Tok::Punct && cur_.text == p; }
  bool isIdent(std::string_view s) const { return cur_.kind == Tok::Ident && cur_.text == s; }
  bool acceptPunct(std::string_view p) {
    if (!isPunct(p)) return false;
    take();
    return true;
  }
  bool acceptIdent(std::string_view s) {
    if (!isIdent(s)) return false;
    take();
    return true;
  }
  Token expectPunct(std::string_view p, std::string_view context = {}) {
    if (!isPunct(p)) {
      std::string msg = "expected '" + std::string(p) + "'";
      if (!context.empty()) msg += " " + std::string(context);
      msg += ", found " + describe(cur_);
      if (p == ";" && isPunct("=")) msg += " (to compare, write '==')";
      fail(cur_.loc, msg);
    }
    return take();
  }
  Token expectIdent(std::string_view what) {
    if (cur_.kind != Tok::Ident)
      fail(cur_.loc, "expected " + std::string(what) + ", found " + describe(cur_));
    return take();
  }
  void expectKeyword(std::string_view kw) {
    if (!isIdent(kw)) fail(cur_.loc, "expected '" + std::string(kw) + "', found " + describe(cur_));
    take();
  }
  [[noreturn]] void fail(SourceLoc loc, std::string message) {
    if (cur_.kind == Tok::End && !open_.empty()) message += unclosed();
    Lexer::fail(loc, std::move(message));
  }

  // What is being read (block, action, method...) and where it opened: a file that ends too
  // early is reported with what it left unclosed, innermost first.
  struct Opened {
    std::string what;
    SourceLoc loc;
  };
  std::vector<Opened> open_;
  struct OpenGuard {
    Parser& p;
    OpenGuard(Parser& parser, std::string what, SourceLoc loc) : p(parser) {
      p.open_.push_back({std::move(what), loc});
    }
    ~OpenGuard() { p.open_.pop_back(); }
  };
  std::string unclosed() const {
    std::string text = " (the file ends inside ";
    for (size_t i = open_.size(); i-- > 0;) {
      if (i + 1 < open_.size()) text += ", inside ";
      text += open_[i].what + " opened at " + std::to_string(open_[i].loc.line) + ":" +
              std::to_string(open_[i].loc.column);
    }
    return text + ": a '}' is missing)";
  }

  // Each operator in a chain `a + b + c` adds a level to the tree being built.
  struct ChainGuard {
    Parser& p;
    int added = 0;
    explicit ChainGuard(Parser& parser) : p(parser) {}
    void next(SourceLoc loc) {
      ++added;
      if (++p.depth_ > kMaxNesting)
        p.fail(loc,
               "expression nests too deeply (more than 1000 levels of brackets, operators or "
               "attribute paths)");
    }
    ~ChainGuard() { p.depth_ -= added; }
  };

  struct DepthGuard {
    Parser& p;
    DepthGuard(Parser& parser, SourceLoc loc) : p(parser) {
      if (++p.depth_ > kMaxNesting)
        p.fail(loc,
               "expression nests too deeply (more than 1000 levels of brackets, operators or "
               "attribute paths)");
    }
    ~DepthGuard() { --p.depth_; }
  };

  // ---- factdatabase ----
  void factStatement(ast::Program& out, bool inBlock) {
    (void)inBlock;
    if (isIdent("define")) {
      take();
      Token what = expectIdent("'entityType' or 'entityAttributes'");
      if (what.text == "entityType") {
        std::vector<ast::TypeDecl> names;
        do {
          ast::TypeDecl t;
          t.loc = cur_.loc;
          t.name = expectIdent("a type name").text;
          names.push_back(std::move(t));
        } while (acceptPunct(","));
        std::string parent;
        if (acceptPunct(":")) parent = expectIdent("a parent type name").text;
        for (auto& t : names) {
          t.parent = parent;
          out.types.push_back(std::move(t));
        }
        expectPunct(";", "after the type declaration");
      } else if (what.text == "entityAttributes") {
        Token owner = expectIdent("a type name");
        OpenGuard item(*this, "'entityAttributes " + owner.text + "'", what.loc);
        expectPunct("{");
        while (!isPunct("}")) {
          ast::AttrDecl a;
          a.loc = cur_.loc;
          a.owner = owner.text;
          Token mod = expectIdent("'static' or 'dynamic'");
          if (mod.text != "static" && mod.text != "dynamic")
            fail(mod.loc, "expected 'static' or 'dynamic', found " + describe(mod));
          a.isStatic = mod.text == "static";
          Token shape = expectIdent("'atom' or 'set'");
          if (shape.text != "atom" && shape.text != "set")
            fail(shape.loc, "expected 'atom' or 'set', found " + describe(shape));
          a.isSet = shape.text == "set";
          a.typeName = expectIdent("an attribute type (int, bool, string or an entity type)").text;
          a.name = expectIdent("an attribute name").text;
          expectPunct(";", "after the attribute declaration");
          out.attributes.push_back(std::move(a));
        }
        expectPunct("}");
        acceptPunct(";");
      } else {
        fail(what.loc,
             "expected 'entityType' or 'entityAttributes' after 'define', found " + describe(what));
      }
      return;
    }
    if (isIdent("function")) {
      functionDecl(out);
      return;
    }
    Token first = expectIdent("an entity name, 'define' or 'function'");
    if (isPunct(".")) {
      take();
      ast::FactAssign f;
      f.loc = first.loc;
      f.entity = first.text;
      f.attr = expectIdent("an attribute name").text;
      if (acceptPunct("<<=")) {
        f.add = true;
      } else if (!acceptPunct("=")) {
        fail(cur_.loc, "expected '=' or '<<=' after '" + first.text + "." + f.attr + "', found " +
                           describe(cur_));
      }
      if (isPunct("{")) {
        auto lit = std::make_unique<ast::Expr>();
        lit->kind = ast::Expr::Kind::SetLit;
        lit->loc = take().loc;
        if (!isPunct("}")) {
          do lit->args.push_back(expr());
          while (acceptPunct(","));
        }
        expectPunct("}", "closing the set");
        f.value = std::move(lit);
      } else {
        f.value = expr();
      }
      expectPunct(";", "after the assignment");
      out.facts.push_back(std::move(f));
      return;
    }
    std::vector<Token> names{first};
    while (acceptPunct(",")) names.push_back(expectIdent("an entity name"));
    expectPunct("=", "(as in 'R1, R2 = new Agent;')");
    expectKeyword("new");
    Token type = expectIdent("a type name");
    expectPunct(";", "after the entity declaration");
    for (auto& n : names) out.entities.push_back({n.loc, n.text, type.text});
  }

  void functionDecl(ast::Program& out) {
    ast::FunctionDecl fn;
    fn.loc = take().loc;
    fn.name = expectIdent("a function name").text;
    fn.params = params();
    expectPunct("=");
    fn.body = expr();
    expectPunct(";", "after the function definition");
    out.functions.push_back(std::move(fn));
  }

  void setting(ast::Program& out) {
    ast::Setting s;
    s.loc = cur_.loc;
    s.name = expectIdent("a setting name").text;
    expectPunct("=");
    s.value = expr();
    expectPunct(";", "after the setting");
    out.settings.push_back(std::move(s));
  }

  void extension(ast::Program& out, const Token& kw) {
    Token open = expectPunct("{");
    ast::ExtensionBlock b;
    b.loc = kw.loc;
    b.keyword = kw.text;
    b.file = file_;
    b.begin = cur_.offset;
    // The body is parsed later by the module that owns this block, from the byte range.
    int depth = 1;
    while (true) {
      if (cur_.kind == Tok::End) fail(open.loc, "unclosed '{' (expected '}' before end of input)");
      if (isPunct("{")) ++depth;
      if (isPunct("}") && --depth == 0) break;
      take();
    }
    b.end = take().offset;
    out.extensions.push_back(std::move(b));
  }

  // ---- social rules ----
  void socialRuleItem(ast::Program& out) {
    using K = ast::SocialRuleDecl::Kind;
    static const std::pair<const char*, K> kKinds[] = {{"wastedTime", K::WastedTime},
                                                       {"effortBalance", K::EffortBalance},
                                                       {"intricacy", K::Intricacy},
                                                       {"undesirableSequence", K::Sequence},
                                                       {"undesirableState", K::State}};
    const char* expected =
        "'humans', 'wastedTime', 'effortBalance', 'intricacy', 'undesirableSequence' or "
        "'undesirableState'";
    Token kw = expectIdent(expected);
    OpenGuard item(*this, "'" + kw.text + "'", kw.loc);
    if (kw.text == "humans") {
      for (auto& n : nameBlock("an agent type or entity")) out.humans.push_back(std::move(n));
      acceptPunct(";");
      return;
    }
    ast::SocialRuleDecl r;
    bool known = false;
    for (auto [text, kind] : kKinds)
      if (kw.text == text) r.kind = kind, known = true;
    if (!known) fail(kw.loc, "expected " + std::string(expected) + ", found " + describe(kw));
    r.loc = kw.loc;
    r.name = expectIdent("a rule name").text;
    expectPunct("{", "opening the rule body");
    while (!isPunct("}")) ruleClause(r, kw.text);
    expectPunct("}");
    acceptPunct(";");
    out.socialRules.push_back(std::move(r));
  }

  // `{ A; B; }`: names, each followed by ';' (the last one may omit it).
  std::vector<ast::NameRef> nameBlock(const char* what) {
    std::vector<ast::NameRef> names;
    expectPunct("{");
    while (!isPunct("}")) {
      Token t = expectIdent(what);
      names.push_back({t.loc, t.text});
      if (!acceptPunct(";") && !acceptPunct(",") && !isPunct("}"))
        expectPunct(";", "after the name");
    }
    expectPunct("}");
    return names;
  }

  // A non-negative integer, optionally followed by '%'.
  void bound(ast::SocialRuleDecl& r, bool percentAllowed) {
    r.boundLoc = cur_.loc;
    if (cur_.kind != Tok::Int) fail(cur_.loc, "expected a number, found " + describe(cur_));
    r.hasBound = true;
    r.bound = take().ival;
    if (isPunct("%")) {
      if (!percentAllowed) fail(cur_.loc, "this bound is a number of links, not a percentage");
      take();
      r.boundPercent = true;
    }
  }

  void ruleClause(ast::SocialRuleDecl& r, const std::string& kindName) {
    using K = ast::SocialRuleDecl::Kind;
    Token c = expectIdent("a rule clause");
    auto wrongKind = [&] {
      fail(c.loc, "'" + c.text + "' is not a clause of '" + kindName + "' rules");
    };
    if (c.text == "hard") {
      r.soft = false;
    } else if (c.text == "penalty") {
      r.penaltyLoc = cur_.loc;
      if (cur_.kind != Tok::Int)
        fail(cur_.loc, "expected the penalty (a number), found " + describe(cur_));
      r.soft = true;
      r.penalty = take().ival;
    } else if (c.text == "off") {
      r.off = true;
    } else if (c.text == "agents") {
      if (r.kind != K::WastedTime && r.kind != K::EffortBalance) wrongKind();
      r.agents = nameBlock("'humans', 'all', an agent type or an agent entity");
      acceptPunct(";");
      return;
    } else if (c.text == "max") {
      if (r.kind != K::WastedTime && r.kind != K::Intricacy) wrongKind();
      bound(r, r.kind == K::WastedTime);
    } else if (c.text == "tolerance") {
      if (r.kind != K::EffortBalance) wrongKind();
      bound(r, true);
      if (!r.boundPercent)
        fail(r.boundLoc,
             "a tolerance is a share: write it as a percentage, as in 'tolerance 20%;'");
    } else if (c.text == "measure") {
      if (r.kind != K::WastedTime) wrongKind();
      r.measureLoc = cur_.loc;
      r.measure = expectIdent("'waiting', 'idle' or 'unoccupied'").text;
    } else if (c.text == "total") {
      if (r.kind != K::WastedTime) wrongKind();
      r.total = true;
    } else if (c.text == "effort") {
      if (r.kind != K::EffortBalance) wrongKind();
      effortBlock(r);
      acceptPunct(";");
      return;
    } else if (c.text == "shares") {
      if (r.kind != K::EffortBalance) wrongKind();
      expectPunct("{");
      while (!isPunct("}")) {
        ast::ShareEntry e;
        Token who = expectIdent("an agent type or entity");
        e.who = {who.loc, who.text};
        expectPunct("=", "(as in 'Human = 2;')");
        if (cur_.kind != Tok::Int)
          fail(cur_.loc, "expected a relative share (a number), found " + describe(cur_));
        e.weight = take().ival;
        if (!acceptPunct(";") && !isPunct("}")) expectPunct(";", "after the share");
        r.shares.push_back(std::move(e));
      }
      expectPunct("}");
      acceptPunct(";");
      return;
    } else if (c.text == "between") {
      if (r.kind != K::Intricacy) wrongKind();
      r.between = nameBlock("'humans', 'all', an agent type or an agent entity");
      if (r.between.size() != 2)
        fail(c.loc,
             "'between' names two agents (or groups of agents), as in 'between { PR2; HUMAN1; };'");
      acceptPunct(";");
      return;
    } else if (c.text == "links") {
      if (r.kind != K::Intricacy) wrongKind();
      r.linksLoc = cur_.loc;
      r.links = expectIdent("'synchronising' or 'crossStream'").text;
    } else if (c.text == "pattern") {
      if (r.kind != K::Sequence) wrongKind();
      expectPunct("{");
      while (!isPunct("}")) {
        r.pattern.push_back(patternStep());
        expectPunct(";", "after the pattern step");
      }
      expectPunct("}");
      acceptPunct(";");
      return;
    } else if (c.text == "within") {
      if (r.kind != K::Sequence) wrongKind();
      r.withinLoc = cur_.loc;
      if (acceptIdent("any")) {
        r.withinAny = true;
      } else {
        if (cur_.kind != Tok::Int)
          fail(cur_.loc, "expected a distance (a number) or 'any', found " + describe(cur_));
        r.within = take().ival;
        if (acceptIdent("on")) r.withinOn = expectIdent("a pattern variable").text;
      }
    } else if (c.text == "condition") {
      if (r.kind != K::State) wrongKind();
      r.condition = block();
      r.hasCondition = true;
      acceptPunct(";");
      return;
    } else if (c.text == "at") {
      if (r.kind != K::State) wrongKind();
      if (acceptIdent("end")) {
        r.everyStep = false;
      } else if (acceptIdent("every")) {
        expectKeyword("step");
        r.everyStep = true;
      } else {
        fail(cur_.loc, "expected 'end' or 'every step', found " + describe(cur_));
      }
    } else {
      fail(c.loc, "unknown rule clause " + describe(c));
    }
    expectPunct(";", "after the clause");
  }

  void effortBlock(ast::SocialRuleDecl& r) {
    expectPunct("{");
    while (!isPunct("}")) {
      ast::EffortEntry e;
      e.loc = cur_.loc;
      e.action = expectIdent("an action name").text;
      if (acceptPunct("(")) {
        e.hasParams = true;
        if (!isPunct(")")) {
          do {
            Token t = expectIdent("a parameter name");
            e.params.push_back({t.text, t.loc});
          } while (acceptPunct(","));
        }
        expectPunct(")", "closing the parameter list");
      }
      expectPunct("=", "(as in 'Pick(A, O, F) = 2;')");
      e.value = expr();
      expectPunct(";", "after the effort");
      r.effort.push_back(std::move(e));
    }
    expectPunct("}");
  }

  ast::PatternStep patternStep() {
    ast::PatternStep s;
    s.loc = cur_.loc;
    s.action = expectIdent("an action name").text;
    expectPunct("(", "opening the argument list");
    if (!isPunct(")")) {
      do {
        ast::PatternArg a;
        a.loc = cur_.loc;
        if (cur_.kind == Tok::Ident && cur_.text != "true" && cur_.text != "false" &&
            cur_.text != "NULL") {
          Token first = take();
          if (cur_.kind == Tok::Ident) {
            a.typeName = first.text;
            a.name = take().text;
          } else {
            a.name = first.text;
          }
        } else {
          a.literal = unary();
          using EK = ast::Expr::Kind;
          if (a.literal->kind != EK::Int && a.literal->kind != EK::String &&
              a.literal->kind != EK::Bool && a.literal->kind != EK::Null)
            fail(a.loc, "a pattern argument is a variable, an entity, '_' or a literal");
        }
        s.args.push_back(std::move(a));
      } while (acceptPunct(","));
    }
    expectPunct(")", "closing the argument list");
    return s;
  }

  // ---- HTN ----
  void htnItem(ast::Program& out) {
    if (isIdent("action")) return action(out);
    if (isIdent("method")) return method(out);
    if (isIdent("function")) return functionDecl(out);
    fail(cur_.loc, "expected 'action', 'method' or 'function', found " + describe(cur_));
  }

  std::vector<ast::Param> params() {
    std::vector<ast::Param> ps;
    expectPunct("(");
    if (!isPunct(")")) {
      do {
        ast::Param p;
        p.loc = cur_.loc;
        p.typeName = expectIdent("a parameter type").text;
        p.name = expectIdent("a parameter name after its type").text;
        ps.push_back(std::move(p));
      } while (acceptPunct(","));
    }
    expectPunct(")", "closing the parameter list");
    return ps;
  }

  void action(ast::Program& out) {
    ast::ActionDecl a;
    a.loc = take().loc;
    a.name = expectIdent("an action name").text;
    OpenGuard item(*this, "action '" + a.name + "'", a.loc);
    a.params = params();
    expectPunct("{", "opening the action body");
    bool seenPre = false, seenEff = false;
    while (!isPunct("}")) {
      Token part = expectIdent("'preconditions', 'effects', 'cost' or 'duration'");
      if (part.text == "preconditions") {
        if (seenPre) fail(part.loc, "second 'preconditions' block in action " + a.name);
        seenPre = true;
        a.preconditions = block();
      } else if (part.text == "effects") {
        if (seenEff) fail(part.loc, "second 'effects' block in action " + a.name);
        seenEff = true;
        a.effects = effectBlock();
      } else if (part.text == "cost" || part.text == "duration") {
        expectPunct("{");
        ast::ExprPtr e = expr();
        acceptPunct(";");
        expectPunct("}");
        (part.text == "cost" ? a.cost : a.duration) = std::move(e);
      } else {
        fail(part.loc,
             "expected 'preconditions', 'effects', 'cost' or 'duration', found " + describe(part));
      }
      acceptPunct(";");
    }
    expectPunct("}");
    acceptPunct(";");
    out.actions.push_back(std::move(a));
  }

  void method(ast::Program& out) {
    ast::MethodDecl m;
    m.loc = take().loc;
    m.name = expectIdent("a method name").text;
    OpenGuard item(*this, "method '" + m.name + "'", m.loc);
    m.params = params();
    expectPunct("{", "opening the method body");
    if (isIdent("goal") || isIdent("empty")) {
      take();
      m.hasGoal = true;
      m.goal = block();
      acceptPunct(";");
    }
    while (!isPunct("}")) {
      ast::Decomposition d;
      d.loc = expectPunct("{", "opening a decomposition").loc;
      while (!isPunct("}")) {
        Token part = expectIdent("'preconditions' or 'subtasks'");
        if (part.text == "preconditions") {
          d.preconditions = block();
        } else if (part.text == "subtasks") {
          subtasks(d);
        } else {
          fail(part.loc, "expected 'preconditions' or 'subtasks', found " + describe(part));
        }
        acceptPunct(";");
      }
      expectPunct("}");
      acceptPunct(";");
      m.decompositions.push_back(std::move(d));
    }
    expectPunct("}");
    acceptPunct(";");
    out.methods.push_back(std::move(m));
  }

  void subtasks(ast::Decomposition& d) {
    OpenGuard item(*this, "'subtasks'", cur_.loc);
    expectPunct("{");
    while (!isPunct("}")) {
      if (cur_.kind == Tok::Ident && peek_.kind == Tok::Punct && peek_.text == "=") {
        d.bindings.push_back(binding());
      } else {
        d.tasks.push_back(taskCall());
      }
    }
    expectPunct("}");
  }

  ast::Binding binding() {
    ast::Binding b;
    b.loc = cur_.loc;
    b.var = take().text;
    take();  // '='
    Token kind = expectIdent("'SELECT', 'SELECTONCE' or 'SELECTORDERED'");
    if (kind.text == "SELECT") {
      b.kind = ast::Binding::Kind::Select;
    } else if (kind.text == "SELECTONCE") {
      b.kind = ast::Binding::Kind::SelectOnce;
    } else if (kind.text == "SELECTORDERED") {
      b.kind = ast::Binding::Kind::SelectOrdered;
    } else {
      fail(kind.loc, "expected 'SELECT', 'SELECTONCE' or 'SELECTORDERED', found " + describe(kind));
    }
    expectPunct("(");
    b.typeName = expectIdent("a type name").text;
    expectPunct(",");
    b.condition = block();
    if (b.kind == ast::Binding::Kind::SelectOrdered) {
      expectPunct(",", "before the ordering relation");
      b.relation = expr();
      expectPunct(",", "before the direction '<' or '>'");
      if (acceptPunct("<")) {
        b.descending = true;
      } else if (acceptPunct(">")) {
        b.descending = false;
      } else {
        fail(cur_.loc, "expected '<' (descending) or '>' (ascending), found " + describe(cur_));
      }
    }
    expectPunct(")");
    expectPunct(";", "after the binding");
    return b;
  }

  ast::TaskCall taskCall() {
    ast::TaskCall t;
    t.loc = cur_.loc;
    if ((cur_.kind == Tok::Int || cur_.kind == Tok::Ident) && peek_.kind == Tok::Punct &&
        peek_.text == ":") {
      t.label = take().text;
      take();
    }
    t.name = expectIdent("a task name (or a binding 'X = SELECT(...)')").text;
    t.args = callArgs();
    if (isPunct(">")) {
      do {
        expectPunct(">", "before a label");
        if (cur_.kind != Tok::Int && cur_.kind != Tok::Ident)
          fail(cur_.loc, "expected a task label after '>', found " + describe(cur_));
        Token l = take();
        t.after.push_back({l.text, l.loc});
      } while (acceptPunct(","));
    }
    expectPunct(";", "after the task");
    return t;
  }

  std::vector<ast::ExprPtr> callArgs() {
    std::vector<ast::ExprPtr> args;
    expectPunct("(", "opening the argument list");
    if (!isPunct(")")) {
      do args.push_back(expr());
      while (acceptPunct(","));
    }
    expectPunct(")", "closing the argument list");
    return args;
  }

  // ---- conditions and effects ----
  ast::Block block() {
    DepthGuard guard(*this, cur_.loc);
    ast::Block b;
    OpenGuard item(*this, "a condition block", cur_.loc);
    expectPunct("{", "opening a condition block");
    while (!isPunct("}")) {
      b.push_back(expr());
      if (!acceptPunct(";") && !isPunct("}")) expectPunct(";", "after the condition");
    }
    expectPunct("}");
    return b;
  }

  ast::EffectList effectBlock() {
    DepthGuard guard(*this, cur_.loc);
    ast::EffectList list;
    OpenGuard item(*this, "an effect block", cur_.loc);
    expectPunct("{", "opening an effect block");
    while (!isPunct("}")) {
      list.push_back(effect());
      while (acceptPunct(";")) {
      }
    }
    expectPunct("}");
    return list;
  }

  ast::Effect effect() {
    ast::Effect e;
    e.loc = cur_.loc;
    if (acceptIdent("IF")) {
      e.kind = ast::Effect::Kind::If;
      e.condition = block();
      e.thenEffects = effectBlock();
      if (acceptIdent("ELSE")) e.elseEffects = effectBlock();
      return e;
    }
    if (acceptIdent("FORALL")) {
      e.kind = ast::Effect::Kind::Forall;
      expectPunct("(");
      e.typeName = expectIdent("a type name").text;
      e.varName = expectIdent("a variable name").text;
      expectPunct(",");
      e.condition = block();
      expectPunct(",");
      e.thenEffects = effectBlock();
      expectPunct(")");
      return e;
    }
    ast::ExprPtr target = postfix();
    if (target->kind == ast::Expr::Kind::Call) {
      e.kind = ast::Effect::Kind::Call;
      e.target = std::move(target);
      expectPunct(";", "after the call");
      return e;
    }
    if (target->kind != ast::Expr::Kind::Attr)
      fail(e.loc, "expected an attribute ('Entity.attribute') on the left of an effect");
    if (acceptPunct("=")) {
      e.kind = ast::Effect::Kind::Assign;
    } else if (acceptPunct("<<=")) {
      e.kind = ast::Effect::Kind::Add;
    } else if (acceptPunct("=>>")) {
      e.kind = ast::Effect::Kind::Remove;
    } else {
      fail(cur_.loc, "expected '=', '<<=' or '=>>' in the effect, found " + describe(cur_));
    }
    e.target = std::move(target);
    e.value = expr();
    expectPunct(";", "after the effect");
    return e;
  }

  ast::ExprPtr make(ast::Expr::Kind kind, SourceLoc loc) {
    auto e = std::make_unique<ast::Expr>();
    e->kind = kind;
    e->loc = loc;
    return e;
  }

  ast::ExprPtr binary(std::string op, SourceLoc loc, ast::ExprPtr a, ast::ExprPtr b) {
    auto e = make(ast::Expr::Kind::Binary, loc);
    e->op = std::move(op);
    e->args.push_back(std::move(a));
    e->args.push_back(std::move(b));
    return e;
  }

  ast::ExprPtr expr() {
    DepthGuard guard(*this, cur_.loc);
    ast::ExprPtr left = conjunction();
    ChainGuard chain(*this);
    while (isPunct("||")) {
      SourceLoc loc = take().loc;
      chain.next(loc);
      left = binary("||", loc, std::move(left), conjunction());
    }
    return left;
  }

  ast::ExprPtr conjunction() {
    ast::ExprPtr left = comparison();
    ChainGuard chain(*this);
    while (isPunct("&&")) {
      SourceLoc loc = take().loc;
      chain.next(loc);
      left = binary("&&", loc, std::move(left), comparison());
    }
    return left;
  }

  ast::ExprPtr comparison() {
    ast::ExprPtr left = additive();
    static const char* const kOps[] = {"==", "!=", "<=", ">=", "<", ">", ">>", "!>>"};
    for (const char* op : kOps) {
      if (isPunct(op)) {
        SourceLoc loc = take().loc;
        ast::ExprPtr right = additive();
        return binary(op, loc, std::move(left), std::move(right));
      }
    }
    return left;
  }

  ast::ExprPtr additive() {
    ast::ExprPtr left = multiplicative();
    ChainGuard chain(*this);
    while (isPunct("+") || isPunct("-")) {
      Token op = take();
      chain.next(op.loc);
      left = binary(op.text, op.loc, std::move(left), multiplicative());
    }
    return left;
  }

  ast::ExprPtr multiplicative() {
    ast::ExprPtr left = unary();
    ChainGuard chain(*this);
    while (isPunct("*") || isPunct("/") || isPunct("%")) {
      Token op = take();
      chain.next(op.loc);
      left = binary(op.text, op.loc, std::move(left), unary());
    }
    return left;
  }

  ast::ExprPtr unary() {
    DepthGuard guard(*this, cur_.loc);
    if (isPunct("-") || isPunct("!")) {
      Token op = take();
      if (op.text == "-" && cur_.kind == Tok::Int) {
        auto e = make(ast::Expr::Kind::Int, op.loc);
        e->ival = -take().ival;
        return e;
      }
      auto e = make(ast::Expr::Kind::Unary, op.loc);
      e->op = op.text;
      e->args.push_back(unary());
      return e;
    }
    return postfix();
  }

  ast::ExprPtr postfix() {
    ast::ExprPtr e = primary();
    ChainGuard chain(*this);
    while (isPunct(".")) {
      SourceLoc loc = take().loc;
      chain.next(loc);
      auto a = make(ast::Expr::Kind::Attr, loc);
      a->text = expectIdent("an attribute name after '.'").text;
      a->args.push_back(std::move(e));
      e = std::move(a);
    }
    return e;
  }

  ast::ExprPtr quantifier(ast::Expr::Kind kind, SourceLoc loc) {
    auto e = make(kind, loc);
    expectPunct("(");
    e->typeName = expectIdent("a type name").text;
    e->varName = expectIdent("a variable name").text;
    expectPunct(",");
    e->blocks.push_back(block());
    expectPunct(",");
    e->blocks.push_back(block());
    expectPunct(")");
    return e;
  }

  ast::ExprPtr primary() {
    SourceLoc loc = cur_.loc;
    if (cur_.kind == Tok::Int) {
      auto e = make(ast::Expr::Kind::Int, loc);
      e->ival = take().ival;
      return e;
    }
    if (cur_.kind == Tok::String) {
      auto e = make(ast::Expr::Kind::String, loc);
      e->text = take().text;
      return e;
    }
    if (acceptPunct("(")) {
      ast::ExprPtr e = expr();
      expectPunct(")");
      return e;
    }
    if (cur_.kind != Tok::Ident) fail(loc, "expected an expression, found " + describe(cur_));
    Token id = take();
    if (id.text == "true" || id.text == "false") {
      auto e = make(ast::Expr::Kind::Bool, loc);
      e->ival = id.text == "true";
      return e;
    }
    if (id.text == "NULL") return make(ast::Expr::Kind::Null, loc);
    if (id.text == "EXIST") return quantifier(ast::Expr::Kind::Exist, loc);
    if (id.text == "FORALL") return quantifier(ast::Expr::Kind::Forall, loc);
    if (id.text == "OR") {
      auto e = make(ast::Expr::Kind::Or, loc);
      bool paren = acceptPunct("(");
      if (!paren) expectPunct("{", "after OR");
      while (!isPunct(paren ? ")" : "}")) {
        e->blocks.push_back(block());
        acceptPunct(",");
      }
      take();
      if (e->blocks.empty()) fail(loc, "OR needs at least one alternative block");
      return e;
    }
    if (id.text == "NOT") {
      auto e = make(ast::Expr::Kind::Not, loc);
      e->blocks.push_back(block());
      return e;
    }
    if (isPunct("(")) {
      auto e = make(ast::Expr::Kind::Call, loc);
      e->text = id.text;
      e->args = callArgs();
      return e;
    }
    auto e = make(ast::Expr::Kind::Name, loc);
    e->text = id.text;
    return e;
  }

  Lexer lex_;
  uint32_t file_;
  Token cur_, peek_;
  int depth_ = 0;
};

template <class F>
bool guarded(DiagnosticSink& sink, F&& f) {
  try {
    f();
    return true;
  } catch (const ParseFailure& failure) {
    sink.error(failure.loc, failure.message);
    return false;
  }
}

}  // namespace

void parseDomainText(const SourceSet& sources, uint32_t file, ast::Program& out,
                     DiagnosticSink& sink) {
  guarded(sink, [&] {
    Parser p(sources.texts[file], file);
    p.domain(out);
  });
}

void parseStateText(const SourceSet& sources, uint32_t file, ast::Program& out,
                    DiagnosticSink& sink) {
  guarded(sink, [&] {
    Parser p(sources.texts[file], file);
    p.state(out);
  });
}

std::vector<ast::TaskCall> parseGoalText(const SourceSet& sources, uint32_t file,
                                         DiagnosticSink& sink) {
  std::vector<ast::TaskCall> tasks;
  guarded(sink, [&] {
    Parser p(sources.texts[file], file);
    tasks = p.goal();
  });
  return tasks;
}

void parseSocialRulesText(const SourceSet& sources, uint32_t file, ast::Program& out,
                          DiagnosticSink& sink) {
  guarded(sink, [&] {
    Parser p(sources.texts[file], file);
    p.socialRulesText(out);
  });
}

bool parseFunctionBinding(const SourceSet& sources, uint32_t file, ast::Program& out,
                          DiagnosticSink& sink) {
  return guarded(sink, [&] {
    Parser p(sources.texts[file], file);
    p.functionBinding(out);
  });
}

}  // namespace hatp
