// The front end on hostile input: random bytes, mutations of the DWR domain, deep nesting, huge
// files and garbage goals. Each input must either compile or be rejected with a DiagnosticError
// carrying at least one error; nothing may crash, hang or throw anything else.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <random>
#include <string>
#include <typeinfo>
#include <vector>

#include "test_util.hpp"

namespace hatp {
namespace {

using Clock = std::chrono::steady_clock;

// HATP_FUZZ_SCALE=N multiplies the number of random inputs, HATP_FUZZ_SEED=S changes the seeds
// (for longer campaigns than the default, deterministic, run).
int fuzzScale() {
  const char* s = std::getenv("HATP_FUZZ_SCALE");
  return s && std::atoi(s) > 0 ? std::atoi(s) : 1;
}
uint32_t fuzzSeed(uint32_t base) {
  const char* s = std::getenv("HATP_FUZZ_SEED");
  return base + (s ? static_cast<uint32_t>(std::strtoul(s, nullptr, 10)) : 0u);
}

// A readable, bounded rendering of an input for failure messages.
std::string show(const std::string& s, size_t limit = 400) {
  std::string out;
  for (size_t i = 0; i < s.size() && i < limit; ++i) {
    unsigned char c = static_cast<unsigned char>(s[i]);
    if (c == '\n') {
      out += "\\n";
    } else if (c == '\\') {
      out += "\\\\";
    } else if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02X", c);
      out += buf;
    }
  }
  if (s.size() > limit) out += "... (" + std::to_string(s.size()) + " bytes)";
  return out;
}

// "" when the outcome is acceptable, otherwise what went wrong.
template <class F>
std::string outcome(F&& f) {
  auto start = Clock::now();
  std::string problem;
  try {
    f();
  } catch (const DiagnosticError& e) {
    bool hasError = false;
    for (const auto& d : e.diagnostics())
      if (d.severity == Severity::Error && !d.message.empty()) hasError = true;
    if (!hasError) problem = "DiagnosticError without an error message";
  } catch (const std::exception& e) {
    problem = std::string("threw ") + typeid(e).name() + ": " + e.what();
  } catch (...) {
    problem = "threw a non-standard exception";
  }
  auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - start).count();
  if (problem.empty() && ms > 2000) problem = "took " + std::to_string(ms) + " ms";
  return problem;
}

std::string compileDomain(const std::string& domain, const std::vector<std::string>& states = {},
                          const std::vector<std::string>& functions = {}) {
  return outcome([&] {
    ModelInput in;
    in.domainName = "fuzz.hatp";
    in.domainText = domain;
    for (size_t i = 0; i < states.size(); ++i)
      in.states.push_back({"state" + std::to_string(i) + ".hatp", states[i]});
    in.functionBindings = functions;
    compileModel(in, FunctionRegistry());
  });
}

const std::string& dwrDomain() {
  static const std::string s = test::readSource("examples/dwr/dwr.hatp");
  return s;
}
const std::string& dwrProblem() {
  static const std::string s = test::readSource("examples/dwr/problem.hatp");
  return s;
}

// Pieces of HATP text, so that random strings get past the lexer now and then.
const std::vector<std::string>& vocabulary() {
  static const std::vector<std::string> v = {"factdatabase",
                                             "HTN",
                                             "timePart",
                                             "define",
                                             "entityType",
                                             "entityAttributes",
                                             "static",
                                             "dynamic",
                                             "atom",
                                             "set",
                                             "new",
                                             "action",
                                             "method",
                                             "goal",
                                             "empty",
                                             "preconditions",
                                             "effects",
                                             "subtasks",
                                             "cost",
                                             "duration",
                                             "SELECT",
                                             "SELECTONCE",
                                             "SELECTORDERED",
                                             "EXIST",
                                             "FORALL",
                                             "IF",
                                             "ELSE",
                                             "OR",
                                             "NOT",
                                             "size",
                                             "function",
                                             "int",
                                             "bool",
                                             "string",
                                             "Agent",
                                             "NULL",
                                             "true",
                                             "false",
                                             "R1",
                                             "C1",
                                             "P21",
                                             "L1",
                                             "Pile",
                                             "Location",
                                             "Container",
                                             "at",
                                             "in",
                                             "adjacent",
                                             "Move",
                                             "Transport",
                                             "abs",
                                             "min",
                                             "max",
                                             "X",
                                             "1",
                                             "-3",
                                             "42",
                                             "\"ROBOT\"",
                                             "``ROBOT''",
                                             "\xE2\x80\x9CROBOT\xE2\x80\x9D",
                                             "{",
                                             "}",
                                             "(",
                                             ")",
                                             ";",
                                             ",",
                                             ".",
                                             ":",
                                             "=",
                                             "==",
                                             "!=",
                                             "<",
                                             "<=",
                                             ">",
                                             ">=",
                                             ">>",
                                             "!>>",
                                             "<<=",
                                             "=>>",
                                             "&&",
                                             "||",
                                             "!",
                                             "+",
                                             "-",
                                             "*",
                                             "/",
                                             "%",
                                             "//",
                                             "/*",
                                             "*/",
                                             "\"",
                                             "``",
                                             "\n",
                                             " "};
  return v;
}

std::string randomBytes(std::mt19937& rng, size_t length, int mode) {
  std::string s;
  const auto& vocab = vocabulary();
  static const std::string punct = "{}()[];,.:=<>!&|+-*/%\"'`_ \n\t";
  while (s.size() < length) {
    switch (mode) {
      case 0:
        s += static_cast<char>(rng() & 0xFF);
        break;  // any byte
      case 1:
        s += static_cast<char>(0x20 + rng() % 95);
        break;  // printable
      case 2:
        s += punct[rng() % punct.size()];
        break;  // punctuation
      default:
        s += vocab[rng() % vocab.size()] + (rng() % 2 ? " " : "");
        break;  // tokens
    }
  }
  return s;
}

std::string mutate(std::mt19937& rng, std::string s) {
  int edits = 1 + static_cast<int>(rng() % 4);
  for (int k = 0; k < edits; ++k) {
    size_t n = s.size();
    size_t pos = n ? rng() % (n + 1) : 0;
    switch (rng() % 7) {
      case 0: {  // delete a range
        size_t len = 1 + rng() % 16;
        if (pos < n) s.erase(pos, len);
        break;
      }
      case 1:  // insert random bytes
        s.insert(pos, randomBytes(rng, 1 + rng() % 8, static_cast<int>(rng() % 4)));
        break;
      case 2:  // replace bytes
        for (size_t i = 0, len = 1 + rng() % 4; i < len && pos + i < n; ++i)
          s[pos + i] = static_cast<char>(rng() & 0xFF);
        break;
      case 3:  // truncate
        s.resize(pos);
        break;
      case 4: {  // duplicate a slice elsewhere
        if (!n) break;
        size_t from = rng() % n, len = 1 + rng() % 200;
        std::string slice = s.substr(from, len);
        s.insert(rng() % (s.size() + 1), slice);
        break;
      }
      case 5: {  // delete one token-ish character (a brace, a semicolon...)
        static const std::string key = "{}();,.=";
        for (size_t tries = 0; tries < 64 && n; ++tries) {
          size_t i = rng() % n;
          if (key.find(s[i]) != std::string::npos) {
            s.erase(i, 1);
            break;
          }
        }
        break;
      }
      default:  // insert a vocabulary word
        s.insert(pos, " " + vocabulary()[rng() % vocabulary().size()] + " ");
        break;
    }
  }
  return s;
}

TEST(Robustness, RandomBytes) {
  std::mt19937 rng(fuzzSeed(20240601));
  for (int i = 0; i < 2000 * fuzzScale(); ++i) {
    std::string garbage = randomBytes(rng, rng() % 300, i % 4);
    std::string problem;
    switch (i % 3) {
      case 0:
        problem = compileDomain(garbage);
        break;
      case 1:
        problem = compileDomain(dwrDomain(), {garbage});
        break;
      default:
        problem = compileDomain(dwrDomain(), {dwrProblem()}, {garbage});
        break;
    }
    ASSERT_EQ(problem, "") << "input " << i << " ("
                           << (i % 3 == 0   ? "domain"
                               : i % 3 == 1 ? "state"
                                            : "--function")
                           << "): \"" << show(garbage) << "\"";
  }
}

TEST(Robustness, MutatedDwrDomain) {
  std::mt19937 rng(fuzzSeed(77));
  int compiled = 0, searched = 0;
  ASSERT_EQ(compileDomain(dwrDomain(), {dwrProblem()}), "");
  for (int i = 0; i < 3000 * fuzzScale(); ++i) {
    bool mutateProblem = i % 5 == 4;
    std::string domain = mutateProblem ? dwrDomain() : mutate(rng, dwrDomain());
    std::string problem = mutateProblem ? mutate(rng, dwrProblem()) : dwrProblem();
    std::shared_ptr<const Model> model;
    std::string outcomeText = outcome([&] {
      ModelInput in;
      in.domainName = "dwr.hatp";
      in.domainText = domain;
      in.states.push_back({"problem.hatp", problem});
      model = compileModel(in, FunctionRegistry());
    });
    ASSERT_EQ(outcomeText, "") << "mutation " << i << ": \""
                               << show(mutateProblem ? problem : domain, 20000) << "\"";
    if (!model) continue;
    ++compiled;
    // A mutant that still compiles must also survive a short search (run-time errors are a
    // status, not an exception).
    Goal goal;
    try {
      goal = compileGoal(*model, "Transport(C1, P21); Transport(C2, P22)");
    } catch (const DiagnosticError&) {
      continue;
    }
    SearchOptions options;
    options.nodeLimit = 300;
    options.timeLimit = std::chrono::milliseconds(200);
    std::string searchProblem = outcome([&] {
      State state(*model);
      search(*model, state, goal, options);
    });
    ASSERT_EQ(searchProblem, "") << "mutation " << i;
    ++searched;
  }
  // The mutations are small enough that some mutants still compile (comments, spacing...).
  EXPECT_GT(compiled, 30);
  EXPECT_GT(searched, 0);
  RecordProperty("compiled", compiled);
  RecordProperty("searched", searched);
}

TEST(Robustness, DeepNesting) {
  const size_t n = 100000;
  const std::string open(n, '('), brace(n, '{'), close(n, ')'), unbrace(n, '}');
  const std::string htn = "HTN { action A() { preconditions { ";
  const std::string eff = "HTN { action A() { effects { ";
  std::string nots, ifs, exists, minus, bangs, ors;
  for (size_t i = 0; i < n / 8; ++i) {
    nots += "NOT{";
    ifs += "IF{true;}{";
    exists += "EXIST(Agent A, {";
    ors += "OR{{";
  }
  for (size_t i = 0; i < n; ++i) {
    minus += "- ";
    bangs += "!";
  }
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"parens", open},
      {"braces", brace},
      {"closers", close + unbrace},
      {"balanced parens in a condition", htn + open + "1" + close + " == 1; }; } }"},
      {"parens in a condition", htn + open},
      {"braces in a condition", htn + brace},
      {"braces in a set literal", "factdatabase { X = new Agent; X.s = " + brace},
      {"braces in effects", eff + brace},
      {"NOT", htn + nots},
      {"OR", htn + ors},
      {"EXIST", htn + exists},
      {"IF effects", eff + ifs},
      {"unary minus", htn + minus + "1 == 1; }; } }"},
      {"negation", htn + bangs + "true; }; } }"},
      {"call arguments", htn +
                             [&] {
                               std::string s;
                               for (size_t i = 0; i < n / 4; ++i) s += "abs(";
                               return s;
                             }()},
      {"task arguments", "HTN { method M() { { subtasks { T(" + open + "); }; } } }"},
  };
  for (const auto& [name, text] : cases) {
    std::string problem = compileDomain(text);
    EXPECT_EQ(problem, "") << name;
    // The same text as a state file and as a function binding.
    EXPECT_EQ(compileDomain(dwrDomain(), {text}), "") << name << " (state)";
    EXPECT_EQ(compileDomain(dwrDomain(), {dwrProblem()}, {"f=" + text}), "")
        << name << " (--function)";
  }
}

TEST(Robustness, DeepNestingIsRejectedWithAMessage) {
  try {
    test::compile("HTN { action A() { preconditions { " + std::string(100000, '('));
    FAIL() << "accepted";
  } catch (const DiagnosticError& e) {
    ASSERT_FALSE(e.diagnostics().empty());
    EXPECT_NE(e.diagnostics()[0].message.find("nests too deeply"), std::string::npos)
        << e.diagnostics()[0].format();
  }
}

// Moderately long chains are legal and mean what they say (the parser rejects trees deeper
// than 1000 levels, see below).
TEST(Robustness, LongButReasonableChains) {
  std::string sum = "1", conj = "true", path = "X";
  for (int i = 1; i < 500; ++i) {
    sum += " + 1";
    conj += " && true";
    path += ".next";
  }
  auto m = test::compile(R"(
factdatabase {
  define entityType T;
  define entityAttributes T { dynamic atom T next; }
  X = new T; X.next = X;
}
HTN { action A() { preconditions { )" +
                         sum + " == 500; " + conj + "; " + path +
                         R"( == X; }; } }
)");
  EXPECT_EQ(test::actionsText(*m, test::plan(*m, "A()")), "A()");
}

TEST(Robustness, HugeFiles) {
  const size_t size = 2 * 1024 * 1024;
  std::mt19937 rng(5);
  // Identifiers separated by spaces: rejected at the second one.
  std::string words;
  while (words.size() < size) words += "ident" + std::to_string(rng() % 100000) + " ";
  EXPECT_EQ(compileDomain(words), "");
  EXPECT_EQ(compileDomain(dwrDomain(), {words}), "");
  // One identifier of 2 MB.
  EXPECT_EQ(compileDomain("factdatabase { define entityType " + std::string(size, 'a') + "; }"),
            "");
  // A 2 MB list of entities: valid, and compiled in reasonable time.
  std::string entities =
      "factdatabase { define entityType T; define entityAttributes T { dynamic atom int v; } ";
  size_t count = 0;
  std::string names;
  while (names.size() < size) {
    if (count) names += ", ";
    names += "E" + std::to_string(count++);
  }
  entities += names + " = new T; E7.v = 3; }";
  auto start = Clock::now();
  std::shared_ptr<const Model> m;
  ASSERT_NO_THROW(m = test::compile(entities));
  EXPECT_LT(std::chrono::duration_cast<std::chrono::seconds>(Clock::now() - start).count(), 5);
  EXPECT_EQ(m->entities.size(), count);
  // A 2 MB comment and a 2 MB string.
  EXPECT_EQ(compileDomain("/*" + std::string(size, '*') + "*/ factdatabase {}"), "");
  EXPECT_EQ(compileDomain("/*" + std::string(size, 'x')), "");
  EXPECT_EQ(compileDomain("factdatabase { X = new Agent; X.s = \"" + std::string(size, 'x')), "");
  EXPECT_EQ(compileDomain("//" + std::string(size, 'x')), "");
}

TEST(Robustness, GarbageGoals) {
  auto model = test::dwr();
  std::mt19937 rng(fuzzSeed(99));
  auto tryGoal = [&](const std::string& text) {
    return outcome([&] { compileGoal(*model, text); });
  };
  const std::string valid = "Transport(C1, P21); Transport(C2, P22)";
  ASSERT_EQ(tryGoal(valid), "");
  for (int i = 0; i < 1500 * fuzzScale(); ++i) {
    std::string g = i % 2 ? randomBytes(rng, rng() % 120, i % 4) : mutate(rng, valid);
    ASSERT_EQ(tryGoal(g), "") << "goal " << i << ": \"" << show(g) << "\"";
  }
  const std::vector<std::string> specials = {"",
                                             ";",
                                             ";;",
                                             "Transport",
                                             "Transport(",
                                             "Transport(C1, P21);",
                                             "Transport(C1, P21) x",
                                             "Transport(C1)",
                                             "Transport(C1, P21, P22)",
                                             "Nope(C1)",
                                             "Transport(P21, C1)",
                                             "Transport(\"ROBOT\", P21)",
                                             "Transport(\"never seen\", P21)",
                                             "Transport(1 + 2, P21)",
                                             "Transport(C1.in, P21)",
                                             "Transport(NULL, NULL)",
                                             "Move(R1, L1, L2, L2)",
                                             "Move(R1)",
                                             "Transport(" + std::string(100000, '(') + ")",
                                             std::string(100000, '('),
                                             std::string(100000, ';'),
                                             "\xFF\xFE",
                                             "Transport(C1, P21) /* unterminated"};
  for (const auto& g : specials) EXPECT_EQ(tryGoal(g), "") << show(g);
}

// ---------------------------------------------------------------------------------------------
// Inputs that once overflowed the stack: each must compile or be rejected with a
// DiagnosticError (the parser bounds the depth of every syntax tree).

// `1 + 1 + ... + 1` with 30000 operands: the parser builds a left-deep tree in a loop (its
// nesting guard does not see it) and ModelBuilder::expr/binaryOp recurse once per operand.
TEST(Robustness, LongOperatorChainIsCompiledOrRejected) {
  std::string sum = "1";
  for (int i = 1; i < 30000; ++i) sum += "+1";
  EXPECT_EQ(compileDomain("HTN { action A() { preconditions { " + sum + " == 1; }; } }"), "");
}

// The same with a syntax error at the end: the parse fails, and destroying the 300000-deep
// syntax tree (unique_ptr<Expr> recursion in ~Expr) overflows the stack. Also in goals.
TEST(Robustness, LongOperatorChainWithSyntaxErrorIsRejected) {
  std::string sum = "1";
  for (int i = 1; i < 300000; ++i) sum += "+1";
  EXPECT_EQ(compileDomain("HTN { action A() { preconditions { " + sum + " +; }; } }"), "");
  auto model = test::dwr();
  EXPECT_EQ(outcome([&] { compileGoal(*model, "Transport(" + sum + " +)"); }), "");
}

// `X.n.n.n...` with 30000 steps: ModelBuilder::attribute recurses once per step.
TEST(Robustness, LongAttributePathIsCompiledOrRejected) {
  std::string path = "X";
  for (int i = 0; i < 30000; ++i) path += ".n";
  EXPECT_EQ(compileDomain("factdatabase { define entityType T; define entityAttributes T { "
                          "dynamic atom T n; } X = new T; }"
                          "HTN { action A() { preconditions { " +
                          path + " == X; }; } }"),
            "");
}

// Two functions calling each other: compiles, then ModelBuilder::collectExpr follows the
// calls into the bodies forever when an action uses one of them.
TEST(Robustness, MutuallyRecursiveFunctionsAreCompiledOrRejected) {
  EXPECT_EQ(compileDomain("HTN {\n  function f(int n) = g(n);\n  function g(int n) = f(n);\n"
                          "  action A() { cost { f(1) }; }\n}\n"),
            "");
}

}  // namespace
}  // namespace hatp
