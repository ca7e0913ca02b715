// The techniques of mode Optimal (remaining-cost bound, duplicate detection, cheapest first):
// a property test on thousands of generated small domains (the proven optimum is the same
// with and without each technique), and tests that fail with the switch off.
#include <gtest/gtest.h>

#include <random>
#include <sstream>
#include <string>

#include "hatp/social_rules.hpp"
#include "hatp/verify.hpp"
#include "test_util.hpp"

namespace hatp::test {
namespace {

// A random domain over objects O1..On: int levels, bool flags, a fuel counter every action
// spends (so every branch ends), actions with constant, function, state-dependent and
// built-in costs (some 0), compound tasks with goals, several methods and decompositions,
// SELECTs (plain and with conditions), recursion, and partial orders.
struct Generated {
  std::string domain, state, goal;
};

Generated generate(uint32_t seed) {
  std::mt19937 rng(seed);
  auto pick = [&](int n) { return static_cast<int>(rng() % static_cast<uint32_t>(n)); };
  const int objects = 2 + pick(2), actions = 2 + pick(3), tasks = 1 + pick(3);
  std::ostringstream d;
  d << "factdatabase {\n  define entityType Obj;\n  define entityType Tank;\n"
       "  define entityAttributes Obj {\n    dynamic atom int level;\n"
       "    dynamic atom bool flag;\n  }\n"
       "  define entityAttributes Tank {\n    dynamic atom int fuel;\n  }\n}\nHTN {\n";
  d << "  function fc(Obj A, Obj B) = " << pick(4) << ";\n";
  auto cost = [&]() -> std::string {
    switch (pick(6)) {
      case 0:
        return "fc(X, Y)";
      case 1:
        return "X.level + " + std::to_string(pick(3));
      case 2:
        return "abs(X.level - Y.level) + 1";
      case 3:
        return "max(" + std::to_string(pick(3)) + ", Y.level)";
      default:
        return std::to_string(pick(5));
    }
  };
  for (int a = 0; a < actions; ++a) {
    d << "  action A" << a << "(Obj X, Obj Y) {\n    preconditions {\n      FUEL.fuel > 0;\n";
    if (pick(2)) d << "      X.level < " << 1 + pick(3) << ";\n";
    if (pick(3) == 0) d << "      X != Y;\n";
    if (pick(3) == 0) d << "      Y.flag == " << (pick(2) ? "true" : "false") << ";\n";
    d << "    };\n    effects {\n      FUEL.fuel = FUEL.fuel - 1;\n";
    if (pick(2)) d << "      X.level = X.level + 1;\n";
    if (pick(2)) d << "      Y.flag = " << (pick(2) ? "true" : "false") << ";\n";
    if (pick(3) == 0) d << "      Y.level = 0;\n";
    d << "    };\n    cost { " << cost() << " };\n  }\n";
  }
  auto subtask = [&](int self) -> std::string {
    std::string arg = pick(2) ? "X" : "Y";
    std::string other = pick(2) ? "X" : "Y";
    if (pick(3) == 0 && tasks > 0) {
      int t = pick(tasks);
      if (t == self && pick(2)) t = pick(tasks);
      return "T" + std::to_string(t) + "(" + arg + ")";
    }
    return "A" + std::to_string(pick(actions)) + "(" + arg + ", " + other + ")";
  };
  for (int t = 0; t < tasks; ++t) {
    d << "  method T" << t << "(Obj X) {\n";
    if (pick(2)) d << "    goal { X.flag == true; };\n";
    int decompositions = 1 + pick(3);
    for (int k = 0; k < decompositions; ++k) {
      d << "    {\n";
      if (pick(3) == 0) d << "      preconditions { X.level < " << 1 + pick(3) << "; };\n";
      d << "      subtasks {\n";
      if (pick(3) == 0)
        d << "        Y = SELECT(Obj, {Y.level <= " << pick(3) << ";});\n";
      else
        d << "        Y = SELECT(Obj, {});\n";
      int n = 1 + pick(3);
      bool ordered = pick(4) != 0;
      for (int s = 0; s < n; ++s) {
        d << "        " << s + 1 << ": " << subtask(t);
        if (s > 0 && (ordered || pick(2))) d << " > " << s;
        d << ";\n";
      }
      d << "      };\n    }\n";
    }
    d << "  }\n";
  }
  d << "}\n";
  // Hard social rules (duplicate detection keys what of the prefix they depend on): a sequence
  // counted on a variable or in plan positions, and a state at the end.
  if (pick(2)) {
    d << "socialRules {\n  undesirableSequence S1 {\n    pattern { A" << pick(actions)
      << "(X, Y); A" << pick(actions) << "(X, Z); };\n";
    if (pick(2))
      d << "    within " << 1 + pick(2) << " on X;\n";
    else
      d << "    within " << 1 + pick(3) << ";\n";
    d << "    hard;\n  }\n";
    if (pick(2))
      d << "  undesirableState S2 {\n    condition { O1.level >= 2; };\n    at end;\n"
           "    hard;\n  }\n";
    d << "}\n";
  }
  std::ostringstream s;
  s << "FUEL = new Tank;\nFUEL.fuel = " << 3 + pick(4) << ";\n";
  for (int o = 1; o <= objects; ++o) s << "O" << o << " = new Obj;\n";
  for (int o = 1; o <= objects; ++o)
    s << "O" << o << ".level = " << pick(2) << ";\nO" << o
      << ".flag = " << (pick(3) == 0 ? "true" : "false") << ";\n";
  std::string goal;
  int goals = 1 + pick(2);
  for (int g = 0; g < goals; ++g)
    goal += (g ? "; " : "") + ("T" + std::to_string(pick(tasks))) + "(O" +
            std::to_string(1 + pick(objects)) + ")";
  return {d.str(), s.str(), goal};
}

struct Outcome {
  PlanStatus status;
  double cost = -1;
  uint64_t nodes = 0;
};

Outcome run(const Model& m, const Goal& goal, SearchOptions o) {
  o.nodeLimit = 50000;
  o.depthLimit = 200;
  State state(m);
  SocialRulesJudge judge(m, state);
  if (!m.socialRules.empty()) o.judge = &judge;
  SearchResult r = search(m, state, goal, o);
  Outcome out{r.status};
  out.nodes = r.stats.nodes;
  if (r.plan) {
    out.cost = r.plan->cost;
    // Every plan is a real one, and the lower bound never exceeds the optimum.
    VerifyResult v = verifyPlan(m, state, goal, resultToJson(m, r));
    EXPECT_TRUE(v.valid) << v.violation;
    EXPECT_LE(r.stats.lowerBound, r.plan->cost + 1e-9);
  }
  return out;
}

TEST(OptimalTechniques, SameOptimumOnThousandsOfRandomProblems) {
  int compared = 0, withPlan = 0, bounded = 0, duplicates = 0, judged = 0;
  for (uint32_t seed = 1; seed <= 3000; ++seed) {
    Generated g = generate(seed);
    std::shared_ptr<const Model> m;
    try {
      m = compile(g.domain, g.state);
    } catch (const DiagnosticError& e) {
      FAIL() << "seed " << seed
             << ": the generator wrote a wrong domain: " << e.diagnostics()[0].format() << "\n"
             << g.domain;
    }
    Goal goal = compileGoal(*m, g.goal);
    SearchOptions off;
    off.remainingCostBound = off.duplicateDetection = off.cheapestFirst = false;
    Outcome base = run(*m, goal, off);
    if (base.status != PlanStatus::Optimal && base.status != PlanStatus::NoPlan) continue;
    ++compared;
    withPlan += base.status == PlanStatus::Optimal;
    judged += !m->socialRules.empty();
    for (int variant = 1; variant < 8; ++variant) {
      SearchOptions o = off;
      o.remainingCostBound = variant & 1;
      o.duplicateDetection = variant & 2;
      o.cheapestFirst = variant & 4;
      Outcome with = run(*m, goal, o);
      ASSERT_EQ(with.status, base.status) << "seed " << seed << " variant " << variant << "\n"
                                          << g.domain << g.state << g.goal;
      ASSERT_EQ(with.cost, base.cost) << "seed " << seed << " variant " << variant << "\n"
                                      << g.domain << g.state << g.goal;
      if (variant == 1 && with.nodes < base.nodes) ++bounded;
      if (variant == 2 && with.nodes < base.nodes) ++duplicates;
    }
  }
  // The generator makes problems worth the comparison: most finish, many have plans, and
  // each technique cuts some searches.
  EXPECT_GT(compared, 1500);
  EXPECT_GT(withPlan, 1000);
  EXPECT_GT(bounded, 100);
  EXPECT_GT(duplicates, 100);
  EXPECT_GT(judged, 500);
  std::cout << compared << " problems compared, " << withPlan << " with a plan; the bound cut "
            << bounded << ", duplicate detection " << duplicates << "; " << judged
            << " with social rules\n";
}

// Two orders reach the same state before D(O1); only the second may go on (A then C right
// after it is undesirable): duplicate detection must tell the prefixes apart by the rule.
TEST(OptimalTechniques, DuplicatesKeepPrefixesAHardRuleTellsApart) {
  const char* domain = R"(
factdatabase {
  define entityType Obj;
  define entityAttributes Obj { dynamic atom bool flag; }
}
HTN {
  action A(Obj X) { effects { X.flag = true; }; cost { 1 }; }
  action B(Obj X) { effects { X.flag = true; }; cost { 1 }; }
  action C(Obj X) { cost { 1 }; }
  method T(Obj X, Obj Y) {
    { subtasks { 1: B(Y); 2: A(X) > 1; }; }
    { subtasks { 1: A(X); 2: B(Y) > 1; }; }
  }
  method D(Obj X) { { subtasks { 1: C(X); }; } }
  method Top(Obj X, Obj Y) { { subtasks { 1: T(X, Y); 2: D(X) > 1; }; } }
}
socialRules {
  undesirableSequence NoAThenC { pattern { A(X); C(X); }; within 1; hard; }
}
)";
  auto m = compile(domain, "O1, O2 = new Obj;\nO1.flag = false;\nO2.flag = false;\n");
  for (bool on : {false, true}) {
    State state(*m);
    SocialRulesJudge judge(*m, state);
    SearchOptions o;
    o.judge = &judge;
    o.remainingCostBound = false;
    o.duplicateDetection = on;
    SearchResult r = search(*m, state, compileGoal(*m, "Top(O1, O2)"), o);
    ASSERT_EQ(r.status, PlanStatus::Optimal) << "duplicates " << on;
    EXPECT_EQ(actionsText(*m, r), "A(O1) B(O2) C(O1)");
  }
}

}  // namespace
}  // namespace hatp::test
