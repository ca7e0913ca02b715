// The search: plans, bindings, partial order, modes, limits, hooks.
#include <gtest/gtest.h>

#include <atomic>
#include <map>
#include <random>
#include <set>

#include "hatp/eval.hpp"
#include "hatp/social_rules.hpp"
#include "hatp/verify.hpp"
#include "test_util.hpp"

namespace hatp::test {
namespace {

const char* kDwrExpected =
    "Take(K1, C1, P11) Load(K1, R1, C1) Move(R1, L1, L2, L2) Unload(K2, R1, C1) "
    "Put(K2, C1, P21) Move(R1, L2, L1, L1) Take(K1, C2, P12) Load(K1, R1, C2) "
    "Move(R1, L1, L2, L2) Unload(K2, R1, C2) Put(K2, C2, P22)";

TEST(Search, DwrLeastCostPlan) {
  auto m = dwr();
  SearchResult r = plan(*m, "Transport(C1,P21); Transport(C2,P22)");
  ASSERT_EQ(r.status, PlanStatus::Optimal) << r.error;
  EXPECT_EQ(actionsText(*m, r), kDwrExpected);
  EXPECT_EQ(r.plan->cost, 21);
  // Agents: the actor first, joint actions list every Agent argument.
  EXPECT_EQ(actionAgents(*m, r.plan->actions[1]), (std::vector<std::string>{"K1", "R1"}));
  EXPECT_EQ(actionAgents(*m, r.plan->actions[2]), (std::vector<std::string>{"R1"}));
  // The tree: two roots, Transport nodes bound S and R as the method says.
  ASSERT_EQ(r.plan->roots.size(), 2u);
  nlohmann::json j = planToJson(*m, *r.plan);
  const auto& root = j["tree"]["nodes"][r.plan->roots[0]];
  EXPECT_EQ(root["task"], "Transport");
  EXPECT_EQ(root["bindings"]["S"], "P11");
  EXPECT_EQ(root["bindings"]["R"], "R1");
  EXPECT_EQ(root["children"].size(), 5u);
}

TEST(Search, DeterministicAndStateRestored) {
  auto m = dwr();
  State state(*m);
  const State before = state;
  Goal g = compileGoal(*m, "Transport(C1,P21); Transport(C2,P22)");
  SearchResult a = search(*m, state, g);
  EXPECT_TRUE(state == before);
  SearchResult b = search(*m, state, g);
  EXPECT_EQ(actionsText(*m, a), actionsText(*m, b));
  EXPECT_EQ(a.stats.nodes, b.stats.nodes);
}

TEST(Search, PlanVerifiesAndTamperingIsCaught) {
  auto m = dwr();
  std::string goal = "Transport(C1,P21); Transport(C2,P22)";
  SearchResult r = plan(*m, goal);
  ASSERT_TRUE(r.plan);
  nlohmann::json j = resultToJson(*m, r);
  State s(*m);
  Goal g = compileGoal(*m, goal);
  VerifyResult ok = verifyPlan(*m, s, g, j);
  EXPECT_TRUE(ok.valid) << ok.violation;
  EXPECT_EQ(ok.actions, 11u);
  EXPECT_EQ(ok.cost, 21);

  nlohmann::json swapped = j;
  std::swap(swapped["actions"][0], swapped["actions"][1]);
  EXPECT_FALSE(verifyPlan(*m, s, g, swapped).valid);

  nlohmann::json wrongArg = j;
  wrongArg["actions"][2]["args"][2] = "L1";
  EXPECT_FALSE(verifyPlan(*m, s, g, wrongArg).valid);

  nlohmann::json wrongCost = j;
  wrongCost["action_cost"] = 20;
  VerifyResult c = verifyPlan(*m, s, g, wrongCost);
  EXPECT_FALSE(c.valid);
  EXPECT_NE(c.violation.find("cost"), std::string::npos) << c.violation;

  // A binding that breaks its SELECT condition.
  nlohmann::json badBinding = j;
  for (auto& n : badBinding["tree"]["nodes"])
    if (n["task"] == "Transport") n["bindings"]["S"] = "P22";
  VerifyResult b = verifyPlan(*m, s, g, badBinding);
  EXPECT_FALSE(b.valid);

  // Dropping an action.
  nlohmann::json shorter = j;
  shorter["actions"].erase(shorter["actions"].size() - 1);
  EXPECT_FALSE(verifyPlan(*m, s, g, shorter).valid);
}

// A small domain where the first candidate of a binding leads nowhere.
const char* kPickDomain = R"(
factdatabase {
  define entityType Box;
  define entityAttributes Box { static atom int weight; dynamic atom bool moved; }
  define entityAttributes Agent { static atom int strength; }
  B1, B2, B3 = new Box;
  A = new Agent;
  B1.weight = 9; B2.weight = 2; B3.weight = 5;
  A.strength = 6;
}
HTN {
  action Lift(Agent X, Box B) {
    preconditions { B.weight <= X.strength; B.moved == false; };
    effects { B.moved = true; };
    cost { B.weight };
  }
  method MoveOne(Agent X) {
    goal { false; };
    { preconditions {}; subtasks { B = SELECT(Box, {B.moved == false;}); 1: Lift(X, B); }; }
  }
  method MoveOnce(Agent X) {
    goal { false; };
    { preconditions {}; subtasks { B = SELECTONCE(Box, {B.moved == false;}); 1: Lift(X, B); }; }
  }
  method MoveHeavyFirst(Agent X) {
    goal { false; };
    { preconditions {}; subtasks {
        B = SELECTORDERED(Box, {B.moved == false;}, weight(B), <); 1: Lift(X, B); }; }
  }
  method MoveLightFirst(Agent X) {
    goal { false; };
    { preconditions {}; subtasks {
        B = SELECTORDERED(Box, {B.moved == false;}, weight(B), >); 1: Lift(X, B); }; }
  }
  function weight(Box B) = B.weight;
}
)";

TEST(Search, SelectOnceLosesWhatSelectFinds) {
  auto m = compile(kPickDomain);
  // SELECT backtracks past B1 (too heavy) to B2.
  SearchResult all = plan(*m, "MoveOne(A)", firstMode());
  ASSERT_EQ(all.status, PlanStatus::First);
  EXPECT_EQ(actionsText(*m, all), "Lift(A, B2)");
  // SELECTONCE commits to B1 and never revisits the choice.
  SearchResult once = plan(*m, "MoveOnce(A)");
  EXPECT_EQ(once.status, PlanStatus::NoPlan);
  // Least cost among SELECT's candidates: B2 (2) beats B3 (5).
  SearchResult best = plan(*m, "MoveOne(A)");
  EXPECT_EQ(actionsText(*m, best), "Lift(A, B2)");
}

TEST(Search, SelectOrderedEnumeratesInRelationOrder) {
  auto m = compile(kPickDomain);
  // `<` is descending (the paper's caption): B1 (9, fails), B3 (5), B2 (2).
  EXPECT_EQ(allPlans(*m, "MoveHeavyFirst(A)"), (std::vector<std::string>{"Lift(A, B3)", "Lift(A, B2)"}));
  EXPECT_EQ(actionsText(*m, plan(*m, "MoveHeavyFirst(A)", firstMode())), "Lift(A, B3)");
  // `>` is ascending.
  EXPECT_EQ(allPlans(*m, "MoveLightFirst(A)"), (std::vector<std::string>{"Lift(A, B2)", "Lift(A, B3)"}));
  // Plain SELECT: declaration order.
  EXPECT_EQ(allPlans(*m, "MoveOne(A)"), (std::vector<std::string>{"Lift(A, B2)", "Lift(A, B3)"}));
}

const char* kOrderDomain = R"(
factdatabase { define entityType T; define entityAttributes Agent { dynamic atom int n; } X = new Agent; }
HTN {
  action a(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; }
  action b(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; }
  action c(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; }
  action d(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; }
  method Chain(Agent X) { goal { false; };
    { preconditions {}; subtasks { 1: a(X); 2: b(X) > 1; 3: c(X); }; } }
  method Free(Agent X) { goal { false; };
    { preconditions {}; subtasks { 1: a(X); 2: b(X); 3: c(X); }; } }
  method Diamond(Agent X) { goal { false; };
    { preconditions {}; subtasks { 1: a(X); 2: b(X) > 1; 3: c(X) > 1; 4: d(X) > 2, > 3; }; } }
  method Nested(Agent X) { goal { false; };
    { preconditions {}; subtasks { 1: Chain2(X); 2: d(X); }; } }
  method Chain2(Agent X) { goal { false; };
    { preconditions {}; subtasks { 1: a(X); 2: b(X) > 1; }; } }
}
)";

TEST(Search, PartialOrderYieldsAllAndOnlyConsistentLinearisations) {
  auto m = compile(kOrderDomain);
  auto chain = allPlans(*m, "Chain(X)");
  std::set<std::string> chainSet(chain.begin(), chain.end());
  EXPECT_EQ(chain.size(), chainSet.size()) << "duplicate linearisations";
  EXPECT_EQ(chainSet, (std::set<std::string>{"a(X) b(X) c(X)", "a(X) c(X) b(X)", "c(X) a(X) b(X)"}));

  auto free = allPlans(*m, "Free(X)");
  EXPECT_EQ(free.size(), 6u);
  EXPECT_EQ(std::set<std::string>(free.begin(), free.end()).size(), 6u);

  auto diamond = allPlans(*m, "Diamond(X)");
  EXPECT_EQ(std::set<std::string>(diamond.begin(), diamond.end()),
            (std::set<std::string>{"a(X) b(X) c(X) d(X)", "a(X) c(X) b(X) d(X)"}));
  EXPECT_EQ(diamond.size(), 2u);

  // A chosen subtask is decomposed completely before the next starts: d never splits a..b.
  auto nested = allPlans(*m, "Nested(X)");
  EXPECT_EQ(std::set<std::string>(nested.begin(), nested.end()),
            (std::set<std::string>{"a(X) b(X) d(X)", "d(X) a(X) b(X)"}));
}

// Random small domains: branch and bound must find exactly the least cost of all plans.
std::string randomDomain(std::mt19937& rng) {
  std::uniform_int_distribution<int> cost(0, 9), pick(0, 99);
  int nActions = 4, nTasks = 3;
  std::string s = "factdatabase { define entityType Item;\n"
                  "define entityAttributes Item { dynamic atom int level; static atom int w; }\n"
                  "I1, I2, I3 = new Item; A = new Agent;\n";
  for (int i = 1; i <= 3; ++i) s += "I" + std::to_string(i) + ".w = " + std::to_string(cost(rng)) + ";\n";
  s += "}\nHTN {\n";
  for (int a = 0; a < nActions; ++a) {
    int threshold = cost(rng) % 4;
    s += "action act" + std::to_string(a) + "(Agent X, Item I) { preconditions { I.level >= " +
         std::to_string(threshold / 2) + "; }; effects { I.level = I.level + " +
         std::to_string(pick(rng) % 3 - 1) + "; }; cost { I.w + " + std::to_string(cost(rng)) + " }; }\n";
  }
  for (int t = 0; t < nTasks; ++t) {
    s += "method task" + std::to_string(t) + "(Agent X) { goal { false; };\n";
    int decomps = 1 + pick(rng) % 3;
    for (int d = 0; d < decomps; ++d) {
      s += " { preconditions {}; subtasks { I = SELECT(Item, {});\n";
      int n = 1 + pick(rng) % 3;
      if (t > 0) n = 1 + pick(rng) % 2;
      for (int k = 1; k <= n; ++k) {
        bool sub = t + 1 < nTasks && pick(rng) < 35;
        std::string call = sub ? "task" + std::to_string(t + 1 + pick(rng) % (nTasks - t - 1)) + "(X)"
                               : "act" + std::to_string(pick(rng) % nActions) + "(X, I)";
        s += "  " + std::to_string(k) + ": " + call;
        if (k > 1 && pick(rng) < 50) s += " > " + std::to_string(1 + pick(rng) % (k - 1));
        s += ";\n";
      }
      s += " }; }\n";
    }
    s += "}\n";
  }
  return s + "}\n";
}

TEST(Search, BranchAndBoundMatchesExhaustiveEnumeration) {
  std::mt19937 rng(12345);
  int withPlans = 0;
  for (int trial = 0; trial < 150; ++trial) {
    std::string text = randomDomain(rng);
    auto m = compile(text);
    double least = std::numeric_limits<double>::infinity();
    size_t count = 0;
    SearchOptions all;
    all.mode = SearchMode::All;
    all.onPlan = [&](const Plan& p) {
      least = std::min(least, p.cost);
      ++count;
    };
    all.nodeLimit = 300000;
    SearchResult exhaustive = plan(*m, "task0(A)", all);
    if (exhaustive.status == PlanStatus::BestBeforeLimit || exhaustive.status == PlanStatus::LimitNoPlan)
      continue;  // too big to enumerate: not a useful trial
    SearchResult bnb = plan(*m, "task0(A)");
    if (count == 0) {
      EXPECT_EQ(bnb.status, PlanStatus::NoPlan) << text;
      continue;
    }
    ++withPlans;
    ASSERT_EQ(bnb.status, PlanStatus::Optimal) << text;
    EXPECT_EQ(bnb.plan->cost, least) << text;
    EXPECT_EQ(exhaustive.plan->cost, least);
    EXPECT_LE(bnb.stats.nodes, exhaustive.stats.nodes);
  }
  EXPECT_GT(withPlans, 50);
}

const char* kLoopDomain = R"(
factdatabase { define entityAttributes Agent { dynamic atom int n; } X = new Agent; }
HTN {
  action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; }
  method Forever(Agent X) { goal { false; };
    { preconditions {}; subtasks { 1: step(X); 2: Forever(X) > 1; }; } }
  method Count(Agent X, int k) { goal { X.n >= k; };
    { preconditions {}; subtasks { 1: step(X); 2: Count(X, k) > 1; }; } }
}
)";

TEST(Search, UnboundedRecursionIsCutAndReported) {
  auto m = compile(kLoopDomain);
  SearchOptions o;
  o.depthLimit = 50000;  // deep, yet no stack overflow: the search keeps its own stacks
  SearchResult r = plan(*m, "Forever(X)", o);
  EXPECT_EQ(r.status, PlanStatus::LimitNoPlan);
  EXPECT_TRUE(r.stats.depthBoundHit);
  EXPECT_EQ(r.stats.maxDepth, 50000u);

  SearchResult counted = plan(*m, "Count(X, 7)");
  ASSERT_EQ(counted.status, PlanStatus::Optimal);
  EXPECT_EQ(counted.plan->actions.size(), 7u);
  EXPECT_FALSE(counted.stats.depthBoundHit);
}

TEST(Search, LimitsAndCancellation) {
  auto m = compile(kLoopDomain);
  SearchOptions nodes;
  nodes.nodeLimit = 2000;
  nodes.depthLimit = 1000000;
  EXPECT_EQ(plan(*m, "Forever(X)", nodes).status, PlanStatus::LimitNoPlan);

  SearchOptions timed;
  timed.timeLimit = std::chrono::milliseconds(30);
  timed.depthLimit = 100000000;
  SearchResult t = plan(*m, "Forever(X)", timed);
  EXPECT_EQ(t.status, PlanStatus::LimitNoPlan);

  std::atomic<bool> cancel{true};
  SearchOptions c;
  c.cancel = &cancel;
  c.depthLimit = 100000000;
  EXPECT_EQ(plan(*m, "Forever(X)", c).status, PlanStatus::Cancelled);

  // Anytime: a plan found before the limit is returned as best_before_limit.
  auto d = dwr();
  SearchOptions few;
  few.nodeLimit = 1024;
  SearchResult best = plan(*d, "Transport(C1,P21); Transport(C2,P22)", few);
  EXPECT_TRUE(best.status == PlanStatus::Optimal || best.status == PlanStatus::BestBeforeLimit);
}

TEST(Search, RunTimeErrorsAreReportedWithPosition) {
  auto m = compile(R"(
factdatabase { define entityAttributes Agent { dynamic atom int n; } X = new Agent; }
HTN {
  action bad(Agent X) { preconditions { 10 / X.n > 1; }; effects {}; }
  action neg(Agent X) { preconditions {}; effects {}; cost { X.n - 5 }; }
}
)");
  SearchResult r = plan(*m, "bad(X)");
  EXPECT_EQ(r.status, PlanStatus::Error);
  EXPECT_NE(r.error.find("test.hatp:4:"), std::string::npos) << r.error;
  EXPECT_NE(r.error.find("division by zero"), std::string::npos) << r.error;
  SearchResult n = plan(*m, "neg(X)");
  EXPECT_EQ(n.status, PlanStatus::Error);
  EXPECT_NE(n.error.find("negative cost"), std::string::npos) << n.error;
}

TEST(Functions, CommandLineConstantsAndInLanguageDefinitions) {
  const char* domain = R"(
factdatabase { define entityType Loc; A, B = new Loc; X = new Agent; }
HTN {
  action go(Agent X, Loc From, Loc To) { preconditions {}; effects {}; cost { travel(From, To) }; }
}
)";
  std::string err = compileError(domain);
  EXPECT_NE(err.find("test.hatp:4:79:"), std::string::npos) << err;
  EXPECT_NE(err.find("unknown function 'travel'"), std::string::npos) << err;
  auto m = compile(domain, "", {"travel=7"});
  EXPECT_EQ(plan(*m, "go(X, A, B)").plan->cost, 7);
  auto m2 = compile(domain, "function travel(Loc F, Loc T) = 2 + 3;");
  EXPECT_EQ(plan(*m2, "go(X, A, B)").plan->cost, 5);
  // The command line overrides a definition in a file.
  auto m3 = compile(domain, "function travel(Loc F, Loc T) = 2 + 3;", {"travel=1"});
  EXPECT_EQ(plan(*m3, "go(X, A, B)").plan->cost, 1);
}

TEST(Functions, PluginLoadedByPath) {
  FunctionRegistry registry;
  registry.loadPlugin(HATP_TEST_PLUGIN);
  auto m = compile(R"(
factdatabase { define entityAttributes Agent { dynamic atom int n; } X = new Agent; X.n = 4; }
HTN {
  action a(Agent X) { preconditions { twice(X.n) == 8; }; effects {}; cost { halfCost() }; }
}
)", "", {}, registry);
  SearchResult r = plan(*m, "a(X); a(X)");
  ASSERT_EQ(r.status, PlanStatus::Optimal);
  EXPECT_DOUBLE_EQ(r.plan->cost, 1.0);
  EXPECT_THROW(registry.loadPlugin("/nonexistent/plugin.so"), std::runtime_error);
}

// Hooks: a hook that refuses an action, and one that keeps state restored by the trail.
class RefuseAgent : public ActionHook, public Undoable {
 public:
  RefuseAgent(const Model& m, std::string name) : m_(m), refused_(m.findEntity(name)) {}
  bool afterApply(const StepView& step, State& state) override {
    ++applied;
    state.pushUndo(this, 1);
    for (uint32_t p : m_.actions[step.action].agentParams)
      if (step.args[p] == static_cast<Value>(refused_)) return false;
    return true;
  }
  void undo(uint64_t) override { --applied; }
  int applied = 0;

 private:
  const Model& m_;
  EntityId refused_;
};

TEST(Search, HooksCanRejectActionsAndUndoWithTheTrail) {
  auto m = compile(R"(
factdatabase { define entityType Job; define entityAttributes Job { dynamic atom bool done; }
  J = new Job; R1, R2 = new Agent; }
HTN {
  action work(Agent A, Job J) { preconditions { J.done == false; }; effects { J.done = true; }; }
  method Do(Job J) { goal { J.done == true; };
    { preconditions {}; subtasks { A = SELECT(Agent, {}); 1: work(A, J); }; } }
}
)");
  RefuseAgent hook(*m, "R1");
  SearchOptions o;
  o.hooks.push_back(&hook);
  SearchResult r = plan(*m, "Do(J)", o);
  ASSERT_TRUE(r.plan);
  EXPECT_EQ(actionsText(*m, r), "work(R2, J)");
  EXPECT_EQ(hook.applied, 0);  // every hook change was undone when the search returned
}

class NoSecondRepeat : public PlanJudge {
 public:
  bool acceptPrefix(std::span<const StepView> steps, const State&) override {
    return steps.size() < 2 || steps[steps.size() - 1].action != steps[steps.size() - 2].action;
  }
  std::optional<double> judgePlan(const Plan& p, const State&) override {
    return p.actions.size() > 2 ? std::optional<double>(10.0) : std::optional<double>(0.0);
  }
};

TEST(Search, JudgePrunesPrefixesAndPenalisesPlans) {
  auto m = compile(kOrderDomain);
  NoSecondRepeat judge;
  SearchOptions o;
  o.judge = &judge;
  SearchResult r = plan(*m, "Chain2(X)", o);
  ASSERT_TRUE(r.plan);
  EXPECT_EQ(r.plan->penalty, 0);
  SearchResult r3 = plan(*m, "Chain(X)", o);
  ASSERT_TRUE(r3.plan);
  EXPECT_EQ(r3.plan->penalty, 10);
  SearchResult none = plan(*m, "a(X); a(X)", o);
  EXPECT_EQ(none.status, PlanStatus::NoPlan);
  EXPECT_GT(none.stats.rejectedByJudge, 0u);
}

// An evaluable predicate with alternatives, as the geometric planner offers: the first two
// "grasps" fail later, the third works.
class GraspPredicate : public ExternalFunction {
 public:
  struct Grasp : Attachment {
    explicit Grasp(uint32_t i) : index(i) {}
    std::string toJson() const override { return "{\"grasp\":" + std::to_string(index) + "}"; }
    uint32_t index;
  };
  BaseKind resultKind() const override { return BaseKind::Bool; }
  FunctionResult call(const FunctionCall& c) const override {
    FunctionResult r;
    r.number = 1;
    r.attachment = std::make_shared<Grasp>(c.alternative);
    r.moreAlternatives = c.alternative < 5;
    return r;
  }
};

TEST(Search, EvaluablePredicateAlternativesAreRetried) {
  FunctionRegistry registry;
  registry.add("canGrasp", std::make_shared<GraspPredicate>());
  auto m = compile(R"(
factdatabase { define entityType Cup; C = new Cup; R = new Agent;
  define entityAttributes Cup { dynamic atom bool held; } }
HTN {
  action pick(Agent R, Cup C) { preconditions { canGrasp(R, C); C.held == false; }; effects { C.held = true; }; }
}
)", "", {}, registry);
  SearchOptions o;
  o.maxAlternatives = 3;
  SearchResult r = plan(*m, "pick(R, C)", o);
  ASSERT_TRUE(r.plan);
  ASSERT_EQ(r.plan->actions[0].attachments.size(), 1u);
  EXPECT_EQ(r.plan->actions[0].attachments[0]->toJson(), "{\"grasp\":0}");
  nlohmann::json j = planToJson(*m, *r.plan);
  EXPECT_EQ(j["actions"][0]["attachments"][0]["grasp"], 0);
}

// A judge that refuses the first two geometric alternatives forces the third.
class RefuseAlternatives : public PlanJudge {
 public:
  bool acceptPrefix(std::span<const StepView>, const State&) override { return true; }
  std::optional<double> judgePlan(const Plan& p, const State&) override {
    if (p.actions[0].alternative < 2) return std::nullopt;
    return 0.0;
  }
};

TEST(Search, LaterFailureRetriesTheSameActionWithTheNextAlternative) {
  FunctionRegistry registry;
  registry.add("canGrasp", std::make_shared<GraspPredicate>());
  auto m = compile(R"(
factdatabase { define entityType Cup; C = new Cup; R = new Agent; }
HTN { action pick(Agent R, Cup C) { preconditions { canGrasp(R, C); }; effects {}; } }
)", "", {}, registry);
  RefuseAlternatives judge;
  SearchOptions o;
  o.judge = &judge;
  o.maxAlternatives = 2;
  EXPECT_EQ(plan(*m, "pick(R, C)", o).status, PlanStatus::NoPlan);
  o.maxAlternatives = 4;
  SearchResult r = plan(*m, "pick(R, C)", o);
  ASSERT_TRUE(r.plan);
  EXPECT_EQ(r.plan->actions[0].alternative, 2u);
  EXPECT_EQ(r.plan->actions[0].attachments[0]->toJson(), "{\"grasp\":2}");
}

TEST(Search, CleanTableLeastCost) {
  auto m = compile(readSource("examples/cleantable/cleantable.hatp"),
                   readSource("examples/cleantable/problem.hatp"));
  // The domain's social rule against putting an object down for the human is disabled
  // explicitly (with it, the handover plan wins: social_rules_test.cpp).
  State initial(*m);
  SocialRulesJudge judge(*m, initial, {{"disable", {"PutDownForHuman"}}});
  SearchOptions options;
  options.judge = &judge;
  SearchResult r = plan(*m, "CleanTable(TABLE1)", options);
  ASSERT_EQ(r.status, PlanStatus::Optimal);
  EXPECT_EQ(r.plan->cost, 14);
  EXPECT_EQ(actionsText(*m, r),
            "Pick(PR2, CUP1, TABLE1) Throw(PR2, CUP1, BIN1) Pick(HUMAN1, CUP2, TABLE1) "
            "Throw(HUMAN1, CUP2, BIN1) Pick(PR2, BOOK1, TABLE1) Place(PR2, BOOK1, TABLE1) "
            "Pick(HUMAN1, BOOK1, TABLE1) PutOnShelf(HUMAN1, BOOK1, SHELF1)");
  // The first plan found is the handover one, costlier.
  SearchResult first = plan(*m, "CleanTable(TABLE1)", firstMode());
  EXPECT_EQ(first.plan->cost, 15);
  EXPECT_NE(actionsText(*m, first).find("GiveObject(PR2, BOOK1, HUMAN1)"), std::string::npos);
}

}  // namespace
}  // namespace hatp::test
