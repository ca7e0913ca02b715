// The observability and beliefs blocks: what they compile to, and diagnostics naming
// file:line:column for bad input.
#include <gmock/gmock.h>

#include "test_util.hpp"

namespace hatp::beliefs::test {
namespace {

using ::testing::HasSubstr;

// A small domain; `extra` is appended (observability / beliefs blocks under test).
std::string domain(const std::string& extra) {
  return R"(factdatabase {
  define entityType Human : Agent;
  define entityType Robot : Agent;
  define entityType Place, Thing;
  define entityAttributes Agent { dynamic atom Place at; }
  define entityAttributes Thing { dynamic atom Place on; dynamic set Place seenAt; static atom int weight; }
  A, B = new Place;
  T = new Thing;
  H1, H2 = new Human;
  R = new Robot;
  T.on = A;
}
HTN {
  function near(Agent X, Agent Y) = X.at == Y.at;
  function sees(Agent X, Thing O) = X.at == O.on;
  function three(Agent X) = 3;
  action Tell(Robot S, Human L, Thing O) { preconditions {}; effects {}; }
  action Move(Robot S, Thing O, Place P) { preconditions {}; effects { O.on = P; }; }
}
)" + extra;
}

std::vector<Diagnostic> errorsOf(const std::string& text) {
  try {
    loadText(text);
  } catch (const DiagnosticError& e) {
    return e.diagnostics();
  }
  return {};
}

TEST(BeliefModel, CompilesTheBlocks) {
  Loaded l = loadText(domain(R"(
observability {
  agents { Human; };
  copresence near;
  observable Thing.on, Agent.at;
  inferable Thing.on if sees;
  inform Tell { Thing.on; Thing.seenAt; };
}
beliefs {
  H1 { T.on = B; T.seenAt = {A, B}; };
  Human { unknown Thing.seenAt; };
}
)"));
  const BeliefModel& bm = *l.beliefs;
  const Model& m = *l.model;
  EXPECT_TRUE(bm.declared);
  ASSERT_EQ(bm.agents.size(), 2u);
  EXPECT_EQ(m.entities[bm.agents[0]].name, "H1");
  EXPECT_EQ(bm.tracked(m.findEntity("R")), -1);
  EXPECT_EQ(m.functions[bm.copresence].name, "near");
  EXPECT_EQ(bm.observable.size(), 2u);
  ASSERT_EQ(bm.inferable.size(), 1u);
  EXPECT_EQ(m.functions[bm.inferable[0].predicate].name, "sees");
  ASSERT_EQ(bm.informs.size(), 1u);
  EXPECT_EQ(bm.informs[0].attrs.size(), 2u);
  EXPECT_EQ(bm.informByAction[m.findAction("Tell")], 0);
  EXPECT_EQ(bm.informByAction[m.findAction("Move")], -1);
  // The initial beliefs: H1 thinks T is on B and has seen it at A and B, then both humans
  // forget where they saw it.
  State world(m);
  auto beliefs = initialBeliefs(bm, world);
  AttrId on = m.findAttribute(m.findType("Thing"), "on");
  AttrId seenAt = m.findAttribute(m.findType("Thing"), "seenAt");
  EntityId t = m.findEntity("T");
  EXPECT_EQ(beliefs[0].atom(on, t), static_cast<Value>(m.findEntity("B")));
  EXPECT_EQ(beliefs[1].atom(on, t), static_cast<Value>(m.findEntity("A")));
  ASSERT_EQ(beliefs[0].set(seenAt, t).size(), 1u);
  EXPECT_EQ(beliefs[0].set(seenAt, t)[0], kUnknown);
  EXPECT_TRUE(differs(world, beliefs[1], seenAt, t));
  auto d = divergences(world, beliefs[0]);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0].attr, on);
}

TEST(BeliefModel, NoBlockNothingTracked) {
  Loaded l = loadText(domain(""));
  EXPECT_FALSE(l.beliefs->declared);
  EXPECT_TRUE(l.beliefs->agents.empty());
}

TEST(BeliefModel, DefaultAgentsAreTheHumans) {
  Loaded l =
      loadText(domain("socialRules { humans { H2; }; }\nobservability { observable Thing.on; }"));
  ASSERT_EQ(l.beliefs->agents.size(), 1u);
  EXPECT_EQ(l.model->entities[l.beliefs->agents[0]].name, "H2");
  auto errors = errorsOf(domain("observability { observable Thing.on; }"));
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_THAT(errors[0].message, HasSubstr("no agent has a belief state"));
}

// Each error names the line and column of the offending word, and all are reported.
TEST(BeliefModel, DiagnosticsNameThePlace) {
  std::string text = domain(R"(observability {
  agents { Human; R2; };
  observable Thing.colour;
  copresence far;
  inferable Thing.on;
  inform Move { Thing.on; };
  frobnicate;
}
)");
  auto errors = errorsOf(text);
  ASSERT_EQ(errors.size(), 6u);
  // The block starts on line 20 of the text.
  EXPECT_EQ(errors[0].format(), "test.hatp:21:19: error: unknown agent or type 'R2'");
  EXPECT_EQ(errors[1].format(), "test.hatp:22:20: error: 'Thing' has no attribute 'colour'");
  EXPECT_THAT(errors[2].format(), HasSubstr("test.hatp:23:14: error: unknown function 'far'"));
  EXPECT_THAT(errors[3].format(), HasSubstr("test.hatp:24:21: error: expected 'if'"));
  EXPECT_THAT(errors[4].format(), HasSubstr("test.hatp:25:10: error: an inform action takes"));
  EXPECT_THAT(errors[5].format(), HasSubstr("test.hatp:26:3: error: expected 'agents'"));
}

TEST(BeliefModel, BadPredicatesAndBeliefs) {
  auto e1 = errorsOf(domain("observability { agents { H1; }; copresence three; }"));
  ASSERT_EQ(e1.size(), 1u);
  EXPECT_THAT(e1[0].message, HasSubstr("takes 1 parameters"));
  auto e2 = errorsOf(domain("observability { agents { H1; }; observable Thing.on if near; }"));
  ASSERT_EQ(e2.size(), 1u);
  EXPECT_THAT(e2[0].message, HasSubstr("parameter 2 of function 'near' must accept a Thing"));
  auto e3 = errorsOf(domain(R"(observability { agents { H1; }; }
beliefs {
  R { T.on = A; };
  H1 { T.on = H2; T.weight = "heavy"; T.on <<= A; T.nothing = 1; };
  H1 { T.seenAt = {A, NULL}; }
})"));
  ASSERT_EQ(e3.size(), 6u);
  EXPECT_THAT(e3[0].format(), HasSubstr(":22:3: error: 'R' has no belief state"));
  EXPECT_THAT(e3[1].format(), HasSubstr(":23:15: error: 'H2' is not a Place"));
  EXPECT_THAT(e3[2].format(), HasSubstr(":23:30: error: expected an integer"));
  EXPECT_THAT(e3[3].format(), HasSubstr(":23:39: error: 'on' is not a set"));
  EXPECT_THAT(e3[4].format(), HasSubstr(":23:53: error: 'Thing' has no attribute 'nothing'"));
  EXPECT_THAT(e3[5].format(), HasSubstr(":24:23: error: a set holds no NULL"));
}

TEST(BeliefModel, LexicalErrorsAndUnclosedThings) {
  auto e1 = errorsOf(domain("observability { agents { H1; }; observable Thing.on # ; }"));
  ASSERT_EQ(e1.size(), 1u);
  EXPECT_THAT(e1[0].message, HasSubstr("unexpected character '#'"));
  auto e2 = errorsOf(domain("observability { agents { H1; }; /* never closed }"));
  ASSERT_FALSE(e2.empty());
  auto e3 = errorsOf(domain("beliefs { H1 { T.on = A; }; }"));
  ASSERT_EQ(e3.size(), 1u);
  EXPECT_THAT(e3[0].message, HasSubstr("needs an 'observability' block"));
  auto e4 = errorsOf(domain("observability { agents { H1 }; inform Tell { Thing.on }; }"));
  EXPECT_TRUE(e4.empty());  // separators are optional before '}'
}

}  // namespace
}  // namespace hatp::beliefs::test

namespace hatp::beliefs::test {
namespace {

// Bad input never crashes: mutated observability and beliefs blocks either compile or give
// diagnostics with a position.
TEST(BeliefModel, MutatedBlocksGiveDiagnostics) {
  std::string base = readFile(example("two_humans.hatp"));
  size_t from = base.find("observability {");
  ASSERT_NE(from, std::string::npos);
  const char bytes[] = "{};,.=<>-\"/*# aZ09\n";
  uint64_t seed = 12345;
  auto next = [&] {
    seed = seed * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<size_t>(seed >> 33);
  };
  int compiled = 0, rejected = 0;
  for (int i = 0; i < 400; ++i) {
    std::string text = base;
    for (int k = 0; k < 3; ++k) {
      size_t pos = from + next() % (text.size() - from);
      switch (next() % 3) {
        case 0:
          text[pos] = bytes[next() % (sizeof bytes - 1)];
          break;
        case 1:
          text.erase(pos, 1 + next() % 8);
          break;
        default:
          text.insert(pos, 1, bytes[next() % (sizeof bytes - 1)]);
          break;
      }
    }
    try {
      loadText(text);
      ++compiled;
    } catch (const DiagnosticError& e) {
      ++rejected;
      ASSERT_FALSE(e.diagnostics().empty());
      for (const Diagnostic& d : e.diagnostics()) EXPECT_GT(d.line, 0u) << d.format();
    }
  }
  EXPECT_GT(rejected, 0);
  EXPECT_EQ(compiled + rejected, 400);
}

}  // namespace
}  // namespace hatp::beliefs::test
