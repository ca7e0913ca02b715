// Social rules: syntax, compilation, overrides, online pruning and complete-plan judgement.
#include "hatp/social_rules.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>

#include "hatp/eval.hpp"
#include "hatp/streams.hpp"
#include "test_util.hpp"

namespace hatp::test {
namespace {

using nlohmann::json;

std::shared_ptr<const Model> cleanTable(std::vector<std::string> ruleTexts = {}) {
  ModelInput in;
  in.domainName = "cleantable.hatp";
  in.domainText = readSource("examples/cleantable/cleantable.hatp");
  in.states.push_back({"problem.hatp", readSource("examples/cleantable/problem.hatp")});
  for (size_t i = 0; i < ruleTexts.size(); ++i)
    in.socialRules.push_back({"rules" + std::to_string(i + 1), ruleTexts[i]});
  return compileModel(in, FunctionRegistry());
}

// Plans `goal` judged by the model's rules with `overrides`; the judge stays for inspection.
struct Judged {
  SearchResult result;
  std::unique_ptr<SocialRulesJudge> judge;
};

Judged judged(const Model& m, const std::string& goal, const json& overrides = nullptr,
              SearchOptions options = {}) {
  Judged j;
  State state(m);
  j.judge = std::make_unique<SocialRulesJudge>(m, state, overrides);
  options.judge = j.judge.get();
  j.result = search(m, state, compileGoal(m, goal), options);
  return j;
}

uint32_t ruleIndex(const SocialRulesJudge& judge, const std::string& name) {
  for (uint32_t i = 0; i < judge.rules().size(); ++i)
    if (judge.rules()[i].name == name) return i;
  ADD_FAILURE() << "no rule " << name;
  return 0;
}

const char* kCleanTable15 =
    "Pick(PR2, CUP1, TABLE1) Throw(PR2, CUP1, BIN1) Pick(HUMAN1, CUP2, TABLE1) "
    "Throw(HUMAN1, CUP2, BIN1) Pick(PR2, BOOK1, TABLE1) GiveObject(PR2, BOOK1, HUMAN1) "
    "PutOnShelf(HUMAN1, BOOK1, SHELF1)";
const char* kCleanTable14 =
    "Pick(PR2, CUP1, TABLE1) Throw(PR2, CUP1, BIN1) Pick(HUMAN1, CUP2, TABLE1) "
    "Throw(HUMAN1, CUP2, BIN1) Pick(PR2, BOOK1, TABLE1) Place(PR2, BOOK1, TABLE1) "
    "Pick(HUMAN1, BOOK1, TABLE1) PutOnShelf(HUMAN1, BOOK1, SHELF1)";

// ---------------------------------------------------------------- the clean-table example

TEST(SocialRules, CleanTableRulesCompile) {
  auto m = cleanTable();
  EXPECT_TRUE(m->warnings.empty());
  ASSERT_EQ(m->socialRules.size(), 2u);
  const SocialRule& seq = m->socialRules[0];
  EXPECT_EQ(seq.name, "PutDownForHuman");
  EXPECT_EQ(seq.kind, SocialRuleKind::UndesirableSequence);
  EXPECT_TRUE(seq.hard);
  EXPECT_TRUE(seq.enabled);
  ASSERT_EQ(seq.steps.size(), 2u);
  EXPECT_EQ(m->actions[seq.steps[0].action].name, "Place");
  EXPECT_EQ(seq.within, 1);
  ASSERT_NE(seq.withinOn, kNone);
  EXPECT_EQ(seq.vars[seq.withinOn].name, "O");
  const SocialRule& state = m->socialRules[1];
  EXPECT_EQ(state.kind, SocialRuleKind::UndesirableState);
  EXPECT_FALSE(state.everyStep);
  ASSERT_EQ(m->humans.size(), 1u);
  EXPECT_EQ(m->entities[m->humans[0]].name, "HUMAN1");
  EXPECT_TRUE(m->isHuman(m->findEntity("HUMAN1")));
  EXPECT_FALSE(m->isHuman(m->findEntity("PR2")));
}

TEST(SocialRules, CleanTableRuleMakesTheHandoverPlanWin) {
  auto m = cleanTable();
  // With the domain's rules the put-down plan (14) is rejected: the handover plan (15) wins.
  Judged with = judged(*m, "CleanTable(TABLE1)");
  ASSERT_EQ(with.result.status, PlanStatus::Optimal) << with.result.error;
  EXPECT_EQ(with.result.plan->cost, 15);
  EXPECT_EQ(with.result.plan->penalty, 0);
  EXPECT_EQ(actionsText(*m, with.result), kCleanTable15);
  uint32_t rule = ruleIndex(*with.judge, "PutDownForHuman");
  EXPECT_GT(with.judge->counters()[rule].rejectedPrefixes, 0u);
  EXPECT_EQ(with.judge->counters()[ruleIndex(*with.judge, "HumanLeftHolding")].rejectedPlans, 0u);

  // Disabled by a request: the put-down plan is the least-cost one again.
  Judged without = judged(*m, "CleanTable(TABLE1)", {{"disable", {"PutDownForHuman"}}});
  ASSERT_EQ(without.result.status, PlanStatus::Optimal);
  EXPECT_EQ(without.result.plan->cost, 14);
  EXPECT_EQ(actionsText(*m, without.result), kCleanTable14);
  EXPECT_EQ(without.judge->counters()[rule].rejectedPrefixes, 0u);

  // The same through the per-rule settings.
  Judged off =
      judged(*m, "CleanTable(TABLE1)", {{"rules", {{"PutDownForHuman", {{"enabled", false}}}}}});
  EXPECT_EQ(off.result.plan->cost, 14);

  // Soft: a penalty of 2 for putting the book down makes it 16 > 15; a penalty of 0.5, 14.5 < 15.
  Judged soft2 =
      judged(*m, "CleanTable(TABLE1)", {{"rules", {{"PutDownForHuman", {{"penalty", 2}}}}}});
  EXPECT_EQ(actionsText(*m, soft2.result), kCleanTable15);
  EXPECT_EQ(soft2.result.plan->cost + soft2.result.plan->penalty, 15);
  Judged soft05 =
      judged(*m, "CleanTable(TABLE1)", {{"rules", {{"PutDownForHuman", {{"penalty", 0.5}}}}}});
  EXPECT_EQ(actionsText(*m, soft05.result), kCleanTable14);
  EXPECT_EQ(soft05.result.plan->cost, 14);
  EXPECT_EQ(soft05.result.plan->penalty, 0.5);
}

TEST(SocialRules, CleanTableReport) {
  auto m = cleanTable();
  Judged j = judged(*m, "CleanTable(TABLE1)");
  ASSERT_TRUE(j.result.plan);
  json out = resultToJson(*m, j.result);
  addSocialRulesReport(out, *j.judge, &*j.result.plan);
  const json& sr = out["social_rules"];
  EXPECT_EQ(sr["humans"], json::array({"HUMAN1"}));
  EXPECT_EQ(sr["online"], true);
  EXPECT_EQ(sr["penalty"], 0);
  ASSERT_EQ(sr["rules"].size(), 2u);
  const json& seq = sr["rules"][0];
  EXPECT_EQ(seq["name"], "PutDownForHuman");
  EXPECT_EQ(seq["kind"], "undesirable_sequence");
  EXPECT_EQ(seq["hard"], true);
  EXPECT_EQ(seq["mode"], "hard");
  EXPECT_EQ(seq["enabled"], true);
  EXPECT_EQ(seq["online"], true);
  EXPECT_EQ(seq["satisfied"], true);
  EXPECT_EQ(seq["penalty"], 0);
  EXPECT_EQ(seq["score"]["value"], 0);
  EXPECT_EQ(seq["score"]["matches"], json::array());
  EXPECT_GT(seq["rejected"].get<uint64_t>(), 0u);
  EXPECT_EQ(seq["rejected"],
            seq["rejected_prefixes"].get<uint64_t>() + seq["rejected_plans"].get<uint64_t>());
  const json& st = sr["rules"][1];
  EXPECT_EQ(st["kind"], "undesirable_state");
  EXPECT_EQ(st["online"], false);  // `at end`: complete plans only
  EXPECT_EQ(st["score"]["at"], "end");
  // Every rejection the search counted is the judge's.
  EXPECT_EQ(j.judge->rejectedPrefixes() + j.judge->rejectedPlans(), j.result.stats.rejectedByJudge);

  // The put-down plan, when the rule is off: reported as violating it, without penalty.
  Judged off = judged(*m, "CleanTable(TABLE1)", {{"disable", {"PutDownForHuman"}}});
  json r = socialRulesReport(*off.judge, &*off.result.plan);
  EXPECT_EQ(r["rules"][0]["enabled"], false);
  EXPECT_EQ(r["rules"][0]["satisfied"], false);
  EXPECT_EQ(r["rules"][0]["penalty"], 0);
  EXPECT_EQ(r["rules"][0]["score"]["matches"], json::parse("[[5, 6]]"));
  // No plan: scores are null.
  json none = socialRulesReport(*off.judge, nullptr);
  EXPECT_TRUE(none["rules"][0]["score"].is_null());
  EXPECT_TRUE(none["penalty"].is_null());
}

TEST(SocialRules, PrefixPruningExpandsFewerNodes) {
  auto m = cleanTable();
  Judged online = judged(*m, "CleanTable(TABLE1)");
  Judged offline = judged(*m, "CleanTable(TABLE1)", {{"online", false}});
  ASSERT_TRUE(online.result.plan && offline.result.plan);
  EXPECT_EQ(actionsText(*m, online.result), actionsText(*m, offline.result));
  EXPECT_EQ(online.result.plan->cost, offline.result.plan->cost);
  EXPECT_LT(online.result.stats.nodes, offline.result.stats.nodes);
  uint32_t rule = ruleIndex(*online.judge, "PutDownForHuman");
  EXPECT_GT(online.judge->counters()[rule].rejectedPrefixes, 0u);
  EXPECT_EQ(online.judge->counters()[rule].rejectedPlans, 0u);
  EXPECT_EQ(offline.judge->counters()[rule].rejectedPrefixes, 0u);
  EXPECT_GT(offline.judge->counters()[rule].rejectedPlans, 0u);
  EXPECT_EQ(offline.judge->rejectedPlans(), offline.result.stats.rejectedByJudge);
}

// ---------------------------------------------------------------- wasted time

// A part is started and finished by the human; in between it must be prepared, by the robot
// (cheap, in parallel: the human then waits 4 for it) or by the human (costly, no waiting).
const char* kWaitDomain = R"(
factdatabase {
  define entityType Robot : Agent;
  define entityType Human : Agent;
  define entityType Part;
  define entityAttributes Agent { static atom int prepCost; }
  define entityAttributes Part {
    dynamic atom bool started; dynamic atom bool prepared; dynamic atom bool done;
  }
  R1 = new Robot;  H1 = new Human;  P1 = new Part;
  R1.prepCost = 1;  H1.prepCost = 3;
}
HTN {
  action Start(Human H, Part P) {
    preconditions { P.started == false; }; effects { P.started = true; };
    cost { 1 }; duration { 1 };
  }
  action Prepare(Agent A, Part P) {
    preconditions { P.prepared == false; }; effects { P.prepared = true; };
    cost { A.prepCost }; duration { 5 };
  }
  action Finish(Human H, Part P) {
    preconditions { P.started == true; P.prepared == true; }; effects { P.done = true; };
    cost { 1 }; duration { 1 };
  }
  method Build(Part P) {
    goal { P.done == true; };
    { subtasks {
        R = SELECT(Robot, {}); H = SELECT(Human, {});
        1: Start(H, P); 2: Prepare(R, P); 3: Finish(H, P) > 1, > 2; }; }
    { subtasks {
        H = SELECT(Human, {});
        1: Start(H, P); 2: Prepare(H, P) > 1; 3: Finish(H, P) > 2; }; }
  }
}
)";

std::shared_ptr<const Model> withRules(const std::string& domain, const std::string& rules,
                                       const std::string& state = "") {
  ModelInput in;
  in.domainName = "test.hatp";
  in.domainText = domain;
  if (!state.empty()) in.states.push_back({"state.hatp", state});
  in.socialRules.push_back({"rules.hatp", rules});
  return compileModel(in, FunctionRegistry());
}

TEST(SocialRules, WastedTimeHardBoundPicksThePlanWhereTheHumanDoesNotWait) {
  auto plain = compile(kWaitDomain);
  SearchResult r = plan(*plain, "Build(P1)");
  ASSERT_TRUE(r.plan);
  EXPECT_EQ(r.plan->cost, 3);
  EXPECT_NE(actionsText(*plain, r).find("Prepare(R1, P1)"), std::string::npos);
  State init(*plain);
  TeamPlan team = analysePlan(*plain, init, *r.plan);
  for (const AgentMetrics& a : team.metrics) {
    if (plain->entities[a.agent].name == "H1") {
      EXPECT_EQ(a.waitingOnOthers, 4);
    }
  }

  // The human may wait at most 2: the robot's help is refused. Judged on prefixes (an
  // absolute bound on waiting only grows).
  auto m = withRules(kWaitDomain, R"(
    humans { Human; };
    wastedTime HumanWaits { agents { humans; }; measure waiting; max 2; hard; }
  )");
  Judged j = judged(*m, "Build(P1)");
  ASSERT_EQ(j.result.status, PlanStatus::Optimal);
  EXPECT_EQ(j.result.plan->cost, 5);
  EXPECT_EQ(actionsText(*m, j.result), "Start(H1, P1) Prepare(H1, P1) Finish(H1, P1)");
  EXPECT_GT(j.judge->counters()[0].rejectedPrefixes, 0u);
  EXPECT_EQ(j.judge->counters()[0].rejectedPlans, 0u);
  json report = socialRulesReport(*j.judge, &*j.result.plan);
  EXPECT_EQ(report["rules"][0]["online"], true);
  EXPECT_EQ(report["rules"][0]["score"]["value"], 0);
  EXPECT_EQ(report["rules"][0]["score"]["bound"], 2);
  EXPECT_EQ(report["rules"][0]["score"]["agents"], json({{"H1", 0}}));
  // The refused plan's score.
  RuleScore refused = j.judge->score(*r.plan)[0];
  EXPECT_FALSE(refused.satisfied);
  EXPECT_EQ(refused.value, 4);
  EXPECT_EQ(refused.violations, 1u);

  // A bound of 4 lets it through.
  Judged loose = judged(*m, "Build(P1)", {{"rules", {{"HumanWaits", {{"max", 4}}}}}});
  EXPECT_EQ(loose.result.plan->cost, 3);

  // As a share of the makespan (6): 50% allows 3 < 4, judged on complete plans only.
  Judged share = judged(*m, "Build(P1)", {{"rules", {{"HumanWaits", {{"max_share", 0.5}}}}}});
  EXPECT_EQ(share.result.plan->cost, 5);
  EXPECT_EQ(share.judge->counters()[0].rejectedPrefixes, 0u);
  EXPECT_GT(share.judge->counters()[0].rejectedPlans, 0u);
  Judged share70 = judged(*m, "Build(P1)", {{"rules", {{"HumanWaits", {{"max_share", 0.7}}}}}});
  EXPECT_EQ(share70.result.plan->cost, 3);  // 4 <= 0.7 x 6

  // The robot's waiting is not bounded by a rule about humans; `unoccupied` counts the time
  // of the makespan an agent is not busy: the human, busy 2 of 6, is unoccupied 4.
  auto u = withRules(kWaitDomain, R"(
    humans { H1; };
    wastedTime Unoccupied { agents { H1; }; measure unoccupied; max 3; penalty 10; }
  )");
  Judged uj = judged(*u, "Build(P1)");
  EXPECT_EQ(uj.result.plan->cost, 5);  // 3 + 10 > 5 + 0
  EXPECT_EQ(uj.result.plan->penalty, 0);
  EXPECT_EQ(uj.judge->score(*r.plan)[0].value, 4);
  EXPECT_EQ(uj.judge->score(*r.plan)[0].penalty, 10);
}

// ---------------------------------------------------------------- effort balancing

// Three dishes to wash, by the robot (cost 1 each) or the human (cost 2 each).
const char* kDishDomain = R"(
factdatabase {
  define entityType Robot : Agent;
  define entityType Human : Agent;
  define entityType Dish;
  define entityAttributes Agent { static atom int washCost; }
  define entityAttributes Dish { dynamic atom bool clean; }
  R1 = new Robot;  H1 = new Human;  D1, D2, D3 = new Dish;
  R1.washCost = 1;  H1.washCost = 2;
}
HTN {
  action Wash(Agent A, Dish D) {
    preconditions { D.clean == false; }; effects { D.clean = true; }; cost { A.washCost };
  }
  method WashOne(Dish D) {
    goal { D.clean == true; };
    { subtasks { A = SELECT(Agent, {}); 1: Wash(A, D); }; }
  }
  method WashAll() {
    { subtasks { 1: WashOne(D1); 2: WashOne(D2) > 1; 3: WashOne(D3) > 2; }; }
  }
}
)";

std::string washers(const Model& m, const SearchResult& r) {
  std::string s;
  if (!r.plan) return "<no plan>";
  for (const auto& a : r.plan->actions) s += m.entities[a.args[0]].name + " ";
  return s;
}

TEST(SocialRules, EffortBalanceChangesWhoDoesWhat) {
  auto plain = compile(kDishDomain);
  SearchResult r = plan(*plain, "WashAll()");
  EXPECT_EQ(washers(*plain, r), "R1 R1 R1 ");  // the robot does everything: cost 3

  // Effort = cost, equal shares within 20%: R1 R1 H1 (efforts 2 and 2, cost 4).
  auto m = withRules(kDishDomain, "effortBalance Fair { tolerance 20%; hard; }");
  Judged j = judged(*m, "WashAll()");
  ASSERT_EQ(j.result.status, PlanStatus::Optimal);
  EXPECT_EQ(j.result.plan->cost, 4);
  EXPECT_EQ(washers(*m, j.result), "R1 R1 H1 ");
  EXPECT_GT(j.judge->counters()[0].rejectedPlans, 0u);
  EXPECT_EQ(j.judge->counters()[0].rejectedPrefixes, 0u);  // complete plans only
  RuleScore s = j.judge->score(*j.result.plan)[0];
  EXPECT_TRUE(s.satisfied);
  EXPECT_EQ(s.value, 0);
  EXPECT_EQ(s.detail["agents"]["H1"]["effort"], 2);
  EXPECT_EQ(s.detail["agents"]["R1"]["share"], 0.5);
  RuleScore all = j.judge->score(*r.plan)[0];
  EXPECT_FALSE(all.satisfied);
  EXPECT_EQ(all.value, 0.5);  // R1 100% against 50%

  // Effort per action: one unit per dish whoever washes it. 2 against 1 is 67% / 33%, out of
  // a 10% tolerance, and 3 dishes cannot be split evenly: no plan.
  auto units = withRules(kDishDomain, R"(
    effortBalance Fair { effort { Wash(A, D) = 1; }; tolerance 10%; hard; }
  )");
  Judged none = judged(*units, "WashAll()");
  EXPECT_EQ(none.result.status, PlanStatus::NoPlan);
  // With 20% (2 against 1 deviates by 17%): the cheapest split, the robot washing two.
  Judged two = judged(*units, "WashAll()", {{"rules", {{"Fair", {{"tolerance", 0.2}}}}}});
  EXPECT_EQ(washers(*units, two.result), "R1 R1 H1 ");
  EXPECT_EQ(two.result.plan->cost, 4);

  // Target shares: the human should take two thirds of the units (within 10%).
  auto shares = withRules(kDishDomain, R"(
    humans { Human; };
    effortBalance HumanDoesMore {
      agents { all; };
      effort { Wash = 1; };          // no parameter list: the action's own parameter names
      shares { Human = 2; Robot = 1; };
      tolerance 10%;
      hard;
    }
  )");
  Judged more = judged(*shares, "WashAll()");
  EXPECT_EQ(washers(*shares, more.result), "R1 H1 H1 ");
  EXPECT_EQ(more.result.plan->cost, 5);

  // Soft: 3 + 5 for the robot alone, against 4 for the split.
  Judged soft = judged(*m, "WashAll()", {{"rules", {{"Fair", {{"penalty", 5}}}}}});
  EXPECT_EQ(washers(*m, soft.result), "R1 R1 H1 ");
  Judged cheap = judged(*m, "WashAll()", {{"rules", {{"Fair", {{"penalty", 0.5}}}}}});
  EXPECT_EQ(washers(*m, cheap.result), "R1 R1 R1 ");
  EXPECT_EQ(cheap.result.plan->penalty, 0.5);
}

// ---------------------------------------------------------------- intricacy

// Items are made and then used by H1. Making costs 1 for R1 or R2 and 3 for H1; an item
// made by a robot and used by the human is a link between their streams.
const char* kLinkDomain = R"(
factdatabase {
  define entityType Robot : Agent;
  define entityType Human : Agent;
  define entityType Item;
  define entityAttributes Agent { static atom int makeCost; }
  define entityAttributes Item { dynamic atom bool made; dynamic atom bool used; static atom Robot maker; }
  R1, R2 = new Robot;  H1 = new Human;  I1, I2, I3 = new Item;
  R1.makeCost = 1;  R2.makeCost = 1;  H1.makeCost = 3;
  I1.maker = R1;  I2.maker = R1;  I3.maker = R2;
}
HTN {
  action Make(Agent A, Item I) {
    preconditions { I.made == false; }; effects { I.made = true; }; cost { A.makeCost };
  }
  action Use(Human H, Item I) {
    preconditions { I.made == true; I.used == false; }; effects { I.used = true; }; cost { 1 };
  }
  method Supply(Item I) {
    goal { I.used == true; };
    { subtasks { R = SELECT(Robot, {R == I.maker;}); 1: Make(R, I); 2: Use(H1, I) > 1; }; }
    { subtasks { 1: Make(H1, I); 2: Use(H1, I) > 1; }; }
  }
  method SupplyAll() {
    { subtasks { 1: Supply(I1); 2: Supply(I2) > 1; 3: Supply(I3) > 2; }; }
  }
}
)";

size_t humanMakes(const Model& m, const SearchResult& r) {
  size_t n = 0;
  if (r.plan)
    for (const auto& a : r.plan->actions)
      if (m.actions[a.action].name == "Make" && m.entities[a.args[0]].name == "H1") ++n;
  return n;
}

TEST(SocialRules, IntricacyBoundsTheLinksBetweenStreams) {
  auto m = withRules(kLinkDomain, R"(
    humans { Human; };
    intricacy FewLinks { max 1; hard; }
    intricacy RobotTwoLinks { max 0; between { R2; humans; }; links crossStream; hard; off; }
  )");
  // Without rules: three robot-made items, three links (cost 6).
  SearchResult free = plan(*m, "SupplyAll()");
  EXPECT_EQ(free.plan->cost, 6);
  State init(*m);
  Judged j = judged(*m, "SupplyAll()");
  ASSERT_EQ(j.result.status, PlanStatus::Optimal);
  EXPECT_EQ(j.result.plan->cost, 10);  // one item by a robot (2), two by the human (4 each)
  EXPECT_EQ(humanMakes(*m, j.result), 2u);
  EXPECT_GT(j.judge->counters()[0].rejectedPrefixes, 0u);  // links only accumulate
  RuleScore s = j.judge->score(*j.result.plan)[0];
  EXPECT_EQ(s.value, 1);
  EXPECT_TRUE(s.satisfied);
  RuleScore three = j.judge->score(*free.plan)[0];
  EXPECT_EQ(three.value, 3);
  EXPECT_EQ(three.violations, 2u);  // two links over the bound
  EXPECT_EQ(three.detail["count"], "synchronising");
  // The links counted are those analysePlan reports (synchronising, one per ordering).
  TeamPlan t = analysePlan(*m, init, *free.plan);
  std::set<std::pair<uint32_t, uint32_t>> sync;
  for (const CausalLink& l : t.links)
    if (l.synchronises) sync.insert({l.from, l.to});
  EXPECT_EQ(sync.size(), 3u);

  // Only the links between R2 and the human, none allowed: I3 is made by the human.
  Judged pair =
      judged(*m, "SupplyAll()", {{"disable", {"FewLinks"}}, {"enable", {"RobotTwoLinks"}}});
  EXPECT_EQ(pair.result.plan->cost, 8);
  EXPECT_EQ(actionsText(*m, pair.result).find("Make(R2"), std::string::npos);
  EXPECT_EQ(pair.judge->score(*free.plan)[1].value, 1);

  // Soft, 1 per link over 0: making an item alone costs 2 more than a link: links are kept.
  Judged soft =
      judged(*m, "SupplyAll()", {{"rules", {{"FewLinks", {{"penalty", 1}, {"max", 0}}}}}});
  EXPECT_EQ(soft.result.plan->cost, 6);
  EXPECT_EQ(soft.result.plan->penalty, 3);
  // 3 per link: the human makes everything (12 against 6 + 9).
  Judged soft3 =
      judged(*m, "SupplyAll()", {{"rules", {{"FewLinks", {{"penalty", 3}, {"max", 0}}}}}});
  EXPECT_EQ(soft3.result.plan->cost, 12);
  EXPECT_EQ(soft3.result.plan->penalty, 0);
  EXPECT_EQ(humanMakes(*m, soft3.result), 3u);
}

// DWR's arrows between streams (the paper's figure 2) go through joint actions: counted as
// synchronising links, none of them cross-stream.
TEST(SocialRules, DwrIntricacyCountsTheJointActionLinks) {
  ModelInput in;
  in.domainText = readSource("examples/dwr/dwr.hatp");
  in.states.push_back({"problem.hatp", readSource("examples/dwr/problem.hatp")});
  in.socialRules.push_back({"rules", R"(
    intricacy Sync { max 100; penalty 1; }
    intricacy Cross { max 0; links crossStream; hard; }
  )"});
  auto m = compileModel(in, FunctionRegistry());
  Judged j = judged(*m, "Transport(C1,P21); Transport(C2,P22)");
  ASSERT_TRUE(j.result.plan);
  EXPECT_EQ(j.result.plan->cost, 21);
  State init(*m);
  TeamPlan t = analysePlan(*m, init, *j.result.plan);
  std::set<std::pair<uint32_t, uint32_t>> sync;
  for (const CausalLink& l : t.links)
    if (l.synchronises) sync.insert({l.from, l.to});
  std::vector<RuleScore> s = j.judge->score(*j.result.plan);
  EXPECT_GT(sync.size(), 0u);
  EXPECT_EQ(s[0].value, static_cast<double>(sync.size()));
  EXPECT_EQ(s[1].value, 0);
}

// ---------------------------------------------------------------- undesirable states

// Fetching a tool: the human picks it up (1), or picks it up and puts it in the box (2).
const char* kToolDomain = R"(
factdatabase {
  define entityType Human : Agent;
  define entityType Tool;
  define entityAttributes Agent { dynamic atom Tool hasInHand; }
  define entityAttributes Tool { dynamic atom bool fetched; dynamic atom bool boxed; }
  H1 = new Human;  T1 = new Tool;
}
HTN {
  action Take(Agent A, Tool T) {
    preconditions { A.hasInHand == NULL; T.fetched == false; };
    effects { A.hasInHand = T; T.fetched = true; };
  }
  action Box(Agent A, Tool T) {
    preconditions { A.hasInHand == T; }; effects { A.hasInHand = NULL; T.boxed = true; };
  }
  method Fetch(Tool T) {
    goal { T.fetched == true; };
    { subtasks { 1: Take(H1, T); }; }
    { subtasks { 1: Take(H1, T); 2: Box(H1, T) > 1; }; }
  }
}
)";

TEST(SocialRules, UndesirableStateAtTheEnd) {
  auto m = withRules(kToolDomain, R"(
    humans { Human; };
    undesirableState HoldingAtEnd {
      condition { EXIST(Human H, {}, {H.hasInHand != NULL;}); };
      at end;
      hard;
    }
  )");
  EXPECT_EQ(actionsText(*m, plan(*m, "Fetch(T1)")), "Take(H1, T1)");
  Judged j = judged(*m, "Fetch(T1)");
  ASSERT_EQ(j.result.status, PlanStatus::Optimal);
  EXPECT_EQ(actionsText(*m, j.result), "Take(H1, T1) Box(H1, T1)");
  EXPECT_EQ(j.judge->counters()[0].rejectedPlans, 1u);
  EXPECT_EQ(j.judge->counters()[0].rejectedPrefixes, 0u);  // the end state is not known before
  // At every step: holding the tool after Take is already undesirable: no plan, and the
  // rule prunes on prefixes.
  Judged every = judged(*m, "Fetch(T1)", {{"rules", {{"HoldingAtEnd", {{"at", "every_step"}}}}}});
  EXPECT_EQ(every.result.status, PlanStatus::NoPlan);
  EXPECT_GT(every.judge->counters()[0].rejectedPrefixes, 0u);
  // Soft at the end, 5: 1 + 5 against 2.
  Judged soft = judged(*m, "Fetch(T1)", {{"rules", {{"HoldingAtEnd", {{"penalty", 5}}}}}});
  EXPECT_EQ(actionsText(*m, soft.result), "Take(H1, T1) Box(H1, T1)");
  Judged cheap = judged(*m, "Fetch(T1)", {{"rules", {{"HoldingAtEnd", {{"penalty", 0.5}}}}}});
  EXPECT_EQ(actionsText(*m, cheap.result), "Take(H1, T1)");
  EXPECT_EQ(cheap.result.plan->penalty, 0.5);
  json report = socialRulesReport(*cheap.judge, &*cheap.result.plan);
  EXPECT_EQ(report["rules"][0]["score"]["violations"], 1);
  EXPECT_EQ(report["rules"][0]["weight"], 0.5);
  EXPECT_EQ(report["rules"][0]["penalised_plans"], 1);
  // Soft at every step: the steps are listed.
  Judged steps = judged(*m, "Fetch(T1)",
                        {{"rules", {{"HoldingAtEnd", {{"at", "every_step"}, {"penalty", 1}}}}}});
  ASSERT_TRUE(steps.result.plan);
  RuleScore s = steps.judge->score(*steps.result.plan)[0];
  EXPECT_EQ(s.detail["steps"], json::array({0}));
}

// ---------------------------------------------------------------- soft rules and the bound

// Soft rules of every kind on the clean table, added to the domain's by a request.
const char* kSoftRules = R"(
  wastedTime HumanWaits { agents { humans; }; max 1; penalty 1; }
  wastedTime RobotIdle { agents { Robot; }; measure idle; max 10%; penalty 2; }
  effortBalance Fair { tolerance 10%; penalty 3; }
  intricacy FewLinks { max 1; penalty 1; }
  undesirableState HumanHolds {
    condition { EXIST(Human H, {}, {H.hasInHand != NULL;}); };
    at every step;
    penalty 1;
    off;
  }
)";

const json kAllSoft = {
    {"rules", {{"PutDownForHuman", {{"penalty", 1}}}, {"HumanLeftHolding", {{"penalty", 2}}}}}};

std::vector<Plan> allPlans(const Model& m, const std::string& goal) {
  std::vector<Plan> plans;
  SearchOptions all;
  all.mode = SearchMode::All;
  all.onPlan = [&](const Plan& p) { plans.push_back(p); };
  State state(m);
  search(m, state, compileGoal(m, goal), all);
  return plans;
}

// Place(robot, O, F) whose next action on O is Pick(human, O, F), counted by hand.
int putDowns(const Model& m, const Plan& p) {
  int n = 0;
  for (size_t i = 0; i < p.actions.size(); ++i) {
    const PlanAction& a = p.actions[i];
    if (m.actions[a.action].name != "Place" || m.isHuman(a.args[0])) continue;
    for (size_t j = i + 1; j < p.actions.size(); ++j) {
      const PlanAction& b = p.actions[j];
      if (std::find(b.args.begin(), b.args.end(), a.args[1]) == b.args.end()) continue;
      if (m.actions[b.action].name == "Pick" && m.isHuman(b.args[0]) && b.args[2] == a.args[2]) ++n;
      break;
    }
  }
  return n;
}

TEST(SocialRules, SoftPenaltiesAndBranchAndBoundMatchAnExhaustiveEnumeration) {
  auto m = cleanTable({kSoftRules});
  State init(*m);
  SocialRulesJudge scorer(*m, init, kAllSoft);
  std::vector<Plan> plans = allPlans(*m, "CleanTable(TABLE1)");
  ASSERT_GT(plans.size(), 20u);
  double best = 1e18;
  std::set<double> totals;
  for (const Plan& p : plans) {
    std::vector<RuleScore> s = scorer.score(p);
    double penalty = 0;
    for (size_t r = 0; r < s.size(); ++r) penalty += s[r].penalty;
    // By hand: the sequence's penalty, and the human's waiting from the schedule.
    EXPECT_EQ(s[0].violations, static_cast<uint32_t>(putDowns(*m, p)));
    TeamPlan t = analysePlan(*m, init, p);
    double humanWait = 0;
    for (const AgentMetrics& a : t.metrics)
      if (m->isHuman(a.agent)) humanWait = std::max(humanWait, a.waitingOnOthers);
    EXPECT_EQ(s[2].penalty, humanWait > 1 ? 1 : 0);
    EXPECT_EQ(s[6].penalty, 0);  // off
    best = std::min(best, p.cost + penalty);
    totals.insert(p.cost + penalty);
  }
  ASSERT_GT(totals.size(), 2u);  // the penalties do tell plans apart
  for (bool online : {true, false}) {
    json o = kAllSoft;
    o["online"] = online;
    Judged j = judged(*m, "CleanTable(TABLE1)", o);
    ASSERT_EQ(j.result.status, PlanStatus::Optimal);
    EXPECT_DOUBLE_EQ(j.result.plan->cost + j.result.plan->penalty, best) << "online " << online;
    double penalty = 0;
    for (const RuleScore& s : j.judge->score(*j.result.plan)) penalty += s.penalty;
    EXPECT_DOUBLE_EQ(j.result.plan->penalty, penalty);
    EXPECT_EQ(j.judge->rejectedPlans() + j.judge->rejectedPrefixes(), 0u);  // nothing is hard
    uint64_t penalised = 0;
    for (const RuleCounters& c : j.judge->counters()) penalised += c.penalisedPlans;
    EXPECT_GT(penalised, 0u);
  }
  // Online, the soft penalties so far bound the search: fewer nodes for the same result.
  json off = kAllSoft;
  off["online"] = false;
  Judged a = judged(*m, "CleanTable(TABLE1)", kAllSoft), b = judged(*m, "CleanTable(TABLE1)", off);
  EXPECT_LE(a.result.stats.nodes, b.result.stats.nodes);
  EXPECT_GE(a.result.stats.prunedByBound, b.result.stats.prunedByBound);
}

// The measures kept for partial plans (links, gaps, matches, states at each step) equal
// those computed from scratch on the prefix as a plan: fed the prefixes of every plan in
// depth-first order, the judge's prefix penalty (one soft rule at a time) is the prefix's.
void checkPrefixMeasures(const Model& m, const std::string& goal, size_t maxPlans) {
  State init(m);
  std::vector<Plan> plans = allPlans(m, goal);
  ASSERT_FALSE(plans.empty());
  if (plans.size() > maxPlans) plans.resize(maxPlans);
  for (size_t rule = 0; rule < m.socialRules.size(); ++rule) {
    const SocialRule& r = m.socialRules[rule];
    if (!judgedOnPrefixes(r)) continue;
    json o = {{"disable", "*"}, {"rules", {{r.name, {{"enabled", true}, {"penalty", 1}}}}}};
    SocialRulesJudge judge(m, init, o);
    SocialRulesJudge scratch(m, init, o);
    const Plan* previous = nullptr;
    for (const Plan& p : plans) {
      size_t common = 0;
      if (previous)
        while (common < p.actions.size() && common < previous->actions.size() &&
               p.actions[common].action == previous->actions[common].action &&
               p.actions[common].args == previous->actions[common].args)
          ++common;
      std::vector<StepView> views;
      State s(m);
      Evaluator ev(m, s);
      Plan prefix;
      for (size_t k = 0; k < p.actions.size(); ++k) {
        const PlanAction& a = p.actions[k];
        const ActionSchema& schema = m.actions[a.action];
        std::vector<Value> frame(std::max<size_t>(schema.frameSize, a.args.size()), kNull);
        std::copy(a.args.begin(), a.args.end(), frame.begin());
        ev.applyEffects(schema.effectsBegin, schema.effectsEnd, frame.data());
        views.push_back({a.action, a.args, a.cost, a.duration});
        prefix.actions.push_back(a);
        if (k + 1 <= common) continue;  // already seen, as the search would not call again
        ASSERT_TRUE(judge.acceptPrefix(views, s));
        double expected = scratch.score(prefix)[rule].penalty;
        ASSERT_EQ(judge.prefixPenalty(), expected)
            << r.name << " after " << k + 1 << " actions of a plan of " << p.actions.size();
      }
      previous = &p;
    }
  }
}

TEST(SocialRules, PrefixMeasuresEqualThoseOfThePrefixAsAPlan) {
  auto clean = cleanTable({kSoftRules, R"(
    undesirableSequence PickThenThrow { pattern { Pick(_, O, _); Throw(_, O, _); }; within any; penalty 1; }
    undesirableSequence NearPicks { pattern { Pick(A, _, _); Pick(B, _, _); }; within 3; penalty 1; }
    undesirableState BookHeld { condition { BOOK1.heldBy != NULL; }; at every step; penalty 1; }
    intricacy Cross { max 0; links crossStream; penalty 1; }
    intricacy RobotHuman { max 0; between { Robot; humans; }; penalty 1; }
    wastedTime AllIdleTotal { agents { all; }; measure idle; max 0; total; penalty 1; }
  )"});
  checkPrefixMeasures(*clean, "CleanTable(TABLE1)", 400);
  ModelInput in;
  in.domainText = readSource("examples/dwr/dwr.hatp");
  in.states.push_back({"problem.hatp", readSource("examples/dwr/problem.hatp")});
  in.socialRules.push_back({"rules", R"(
    intricacy Sync { max 0; penalty 1; }
    intricacy K1R1 { max 0; between { K1; R1; }; penalty 1; }
    wastedTime Waiting { max 0; penalty 1; }
    wastedTime Idle { measure idle; max 2; penalty 1; }
  )"});
  auto dwr = compileModel(in, FunctionRegistry());
  checkPrefixMeasures(*dwr, "Transport(C1,P21); Transport(C2,P22)", 60);
}

// Random valid plans of a domain with joint actions (Give), agentless actions (Tick) and
// durations that differ per agent: every prefix, fed in order, against the prefix as a plan.
const char* kRandomDomain = R"(
factdatabase {
  define entityType Loc, Obj, Clock;
  define entityAttributes Agent { dynamic atom Loc at; dynamic atom Obj hand; static atom int speed; }
  define entityAttributes Loc { dynamic set Obj items; }
  define entityAttributes Obj { dynamic atom Loc loc; }
  define entityAttributes Clock { dynamic atom int t; }
}
HTN {
  action Move(Agent A, Loc F, Loc T) {
    preconditions { A.at == F; F != T; }; effects { A.at = T; }; duration { A.speed };
  }
  action Pick(Agent A, Obj O, Loc L) {
    preconditions { A.at == L; O.loc == L; A.hand == NULL; };
    effects { A.hand = O; O.loc = NULL; L.items =>> O; }; duration { 1 };
  }
  action Drop(Agent A, Obj O, Loc L) {
    preconditions { A.hand == O; A.at == L; };
    effects { A.hand = NULL; O.loc = L; L.items <<= O; }; duration { 2 };
  }
  action Give(Agent A, Obj O, Agent B, Loc L) {
    preconditions { A != B; A.hand == O; B.hand == NULL; A.at == L; B.at == L; };
    effects { A.hand = NULL; B.hand = O; }; duration { 3 };
  }
  action Tick(Clock C) { preconditions { C.t < 1000; }; effects { C.t = C.t + 1; }; duration { 2 }; }
}
)";

std::string randomProblem(int agents, int locs, int objs) {
  return "K1 = new Clock;\nK1.t = 0;\n" + randomEntities(agents, locs, objs) +
         randomFacts(agents, locs, objs);
}

// The clock always ticks: kept rare.
Plan randomPlan(const Model& m, size_t length, std::mt19937& rng) {
  return test::randomPlan(m, length, rng, {"Tick"}, 6);
}

TEST(SocialRules, PrefixMeasuresOnRandomPlans) {
  const char* rules = R"(
    intricacy Sync { max 0; penalty 1; }
    intricacy Cross { max 0; links crossStream; penalty 1; }
    intricacy Pair { max 0; between { A1; A2; }; penalty 1; }
    wastedTime Wait { max 0; penalty 1; }
    wastedTime IdleTotal { measure idle; max 3; total; penalty 1; }
    undesirableSequence PickGive { pattern { Pick(A, O, L); Give(A, O, B, L); }; within 3; penalty 1; }
    undesirableSequence DropPick { pattern { Drop(_, O, L); Pick(_, O, L); }; within 1 on O; penalty 1; }
    undesirableState Holding { condition { EXIST(Agent X, {}, {X.hand != NULL;}); }; at every step; penalty 1; }
  )";
  std::mt19937 rng(4242);
  for (int round = 0; round < 8; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    auto m =
        withRules(kRandomDomain, rules, randomProblem(2 + round % 4, 2 + round % 2, 2 + round % 3));
    State init(*m);
    Plan p = randomPlan(*m, 30 + 4 * round, rng);
    ASSERT_GE(p.actions.size(), 20u);
    for (size_t rule = 0; rule < m->socialRules.size(); ++rule) {
      const std::string& name = m->socialRules[rule].name;
      json o = {{"disable", "*"}, {"enable", {name}}};
      SocialRulesJudge judge(*m, init, o), scratch(*m, init, o);
      std::vector<StepView> views;
      State s(*m);
      Evaluator ev(*m, s);
      Plan prefix;
      uint32_t last = 0;
      for (size_t k = 0; k < p.actions.size(); ++k) {
        const PlanAction& a = p.actions[k];
        const ActionSchema& schema = m->actions[a.action];
        std::vector<Value> frame(std::max<size_t>(schema.frameSize, a.args.size()), kNull);
        std::copy(a.args.begin(), a.args.end(), frame.begin());
        ev.applyEffects(schema.effectsBegin, schema.effectsEnd, frame.data());
        views.push_back({a.action, a.args, a.cost, a.duration});
        prefix.actions.push_back(a);
        ASSERT_TRUE(judge.acceptPrefix(views, s));
        uint32_t expected = scratch.score(prefix)[rule].violations;
        ASSERT_EQ(judge.prefixPenalty(), expected) << name << " after " << k + 1 << " actions";
        EXPECT_GE(expected, last) << name << ": not monotone";
        last = expected;
      }
    }
  }
}

// ---------------------------------------------------------------- sequence patterns

const char* kPatternDomain = R"(
factdatabase {
  define entityType Robot : Agent;
  define entityType Human : Agent;
  define entityType Obj;
  R1 = new Robot;  H1 = new Human;  O1, O2 = new Obj;
}
HTN {
  action Put(Agent X, Obj O, int N) { }
  action Get(Agent X, Obj O) { }
  action Wait(Agent X) { }
}
)";

PlanAction step(const Model& m, const std::string& action, std::vector<std::string> args) {
  PlanAction a;
  a.action = m.findAction(action);
  for (const auto& s : args) {
    EntityId e = m.findEntity(s);
    a.args.push_back(e != kNone ? static_cast<Value>(e) : std::stoll(s));
  }
  return a;
}

TEST(SocialRules, SequencePatterns) {
  auto m = withRules(kPatternDomain, R"(
    undesirableSequence Next { pattern { Put(Robot R, O, _); Get(Human H, O); }; hard; }
    undesirableSequence Near { pattern { Put(Robot R, O, _); Get(Human H, O); }; within 2; hard; }
    undesirableSequence Later { pattern { Put(Robot R, O, _); Get(Human H, O); }; within any; hard; }
    undesirableSequence NextOnO { pattern { Put(Robot R, O, _); Get(Human H, O); }; within 1 on O; hard; }
    undesirableSequence Const { pattern { Put(_, O1, 3); Get(_, O1); }; within any; hard; }
    undesirableSequence Three { pattern { Put(R, O, _); Wait(R); Get(H, O); }; within 2; hard; }
    undesirableSequence Twice { pattern { Get(X, O); Get(X, O); }; within any; hard; }
    undesirableSequence TypedAny { pattern { Put(Robot _, O, _); Get(Human _, O); }; hard; }
  )");
  Plan p;
  p.actions = {step(*m, "Put", {"R1", "O1", "3"}), step(*m, "Wait", {"R1"}),
               step(*m, "Get", {"H1", "O1"}),      step(*m, "Put", {"R1", "O2", "1"}),
               step(*m, "Get", {"H1", "O2"}),      step(*m, "Put", {"H1", "O1", "3"}),
               step(*m, "Get", {"H1", "O1"}),      step(*m, "Get", {"H1", "O1"})};
  State init(*m);
  SocialRulesJudge judge(*m, init);
  std::vector<RuleScore> s = judge.score(p);
  std::map<std::string, json> matches;
  for (size_t r = 0; r < s.size(); ++r) {
    matches[m->socialRules[r].name] = s[r].detail["matches"];
    EXPECT_EQ(s[r].value, static_cast<double>(s[r].detail["matches"].size()))
        << m->socialRules[r].name;
    EXPECT_EQ(s[r].satisfied, s[r].value == 0);
  }
  EXPECT_EQ(matches["Next"], json::parse("[[3,4]]"));
  EXPECT_EQ(matches["Near"], json::parse("[[0,2],[3,4]]"));
  EXPECT_EQ(matches["Later"], json::parse("[[0,2],[0,6],[0,7],[3,4]]"));
  EXPECT_EQ(matches["NextOnO"], json::parse("[[0,2],[3,4]]"));  // Put(H1, O1) comes between 0 and 6
  EXPECT_EQ(matches["Const"], json::parse("[[0,2],[0,6],[0,7],[5,6],[5,7]]"));
  EXPECT_EQ(matches["Three"], json::parse("[[0,1,2]]"));
  EXPECT_EQ(matches["Twice"], json::parse("[[2,6],[2,7],[6,7]]"));
  EXPECT_EQ(matches["TypedAny"], json::parse("[[3,4]]"));

  // Online: each prefix adds the matches that end at its last action.
  std::vector<StepView> views;
  for (size_t k = 0; k < p.actions.size(); ++k) {
    views.push_back({p.actions[k].action, p.actions[k].args, 0, 1});
    json o = {{"disable", "*"}, {"rules", {{"Later", {{"enabled", true}, {"penalty", 1}}}}}};
    SocialRulesJudge soft(*m, init, o);
    for (size_t i = 1; i <= views.size(); ++i)
      EXPECT_TRUE(soft.acceptPrefix(std::span<const StepView>(views.data(), i), init));
    const int expected[] = {0, 0, 1, 1, 2, 2, 3, 4};
    EXPECT_EQ(soft.prefixPenalty(), expected[k]) << k;
  }
  // Hard: the prefix ending with the first match is refused, and counted.
  SocialRulesJudge hard(*m, init, {{"disable", "*"}, {"enable", {"Next"}}});
  bool accepted = true;
  size_t k = 0;
  for (; k < p.actions.size() && accepted; ++k)
    accepted = hard.acceptPrefix(std::span<const StepView>(views.data(), k + 1), init);
  EXPECT_FALSE(accepted);
  EXPECT_EQ(k, 5u);  // refused after action 4
  EXPECT_EQ(hard.counters()[0].rejectedPrefixes, 1u);
  EXPECT_EQ(hard.rejectedPrefixes(), 1u);
}

// ---------------------------------------------------------------- errors

// The first error (or warning, with `warnings`) of compiling the clean table with `rules`.
std::string ruleDiagnostic(const std::string& rules, bool warnings = false) {
  try {
    auto m = cleanTable({rules});
    if (warnings && !m->warnings.empty()) return m->warnings[0].format();
  } catch (const DiagnosticError& e) {
    for (const auto& d : e.diagnostics())
      if (d.severity == Severity::Error) return d.format();
  }
  return "";
}

TEST(SocialRules, CompileErrorsNameThePlaceAndTheProblem) {
  auto has = [](const std::string& message, const std::string& part) {
    return message.find(part) != std::string::npos;
  };
  std::string e = ruleDiagnostic("wastedTime W {\n  max 2;\n  foo;\n}");
  EXPECT_TRUE(has(e, "rules1:3:3:") && has(e, "unknown rule clause 'foo'")) << e;
  e = ruleDiagnostic("intricacy I { tolerance 10%; }");
  EXPECT_TRUE(has(e, "'tolerance' is not a clause of 'intricacy' rules")) << e;
  e = ruleDiagnostic("intricacy I { max 10%; }");
  EXPECT_TRUE(has(e, "not a percentage")) << e;
  e = ruleDiagnostic("undesirableSequence S { pattern { Place(R, O, F); Fly(R); }; }");
  EXPECT_TRUE(has(e, "unknown action 'Fly' in the pattern")) << e;
  e = ruleDiagnostic("undesirableSequence S { pattern { Place(R, O); Pick(R, O, F); }; }");
  EXPECT_TRUE(has(e, "takes 3 arguments, 2 given")) << e;
  e = ruleDiagnostic(
      "undesirableSequence S { pattern { Place(R, O, F); Throw(R, X, B); }; within 1 on O; }");
  EXPECT_TRUE(has(e, "'O' must occur in every step")) << e;
  e = ruleDiagnostic(
      "undesirableSequence S { pattern { Place(R, O, F); Pick(R, O, F); }; within 1 on Z; }");
  EXPECT_TRUE(has(e, "no pattern variable is named 'Z'")) << e;
  e = ruleDiagnostic("undesirableSequence S { pattern { Place(R, O, F); }; }");
  EXPECT_TRUE(has(e, "at least two actions")) << e;
  e = ruleDiagnostic(
      "undesirableSequence S { pattern { Place(Robot R, O, F); Pick(Human R, O, F); }; }");
  EXPECT_TRUE(has(e, "declared with two types")) << e;
  e = ruleDiagnostic(
      "undesirableSequence S { pattern { Place(Robot PR2, O, F); Pick(R, O, F); }; }");
  EXPECT_TRUE(has(e, "'PR2' is an entity")) << e;
  e = ruleDiagnostic(
      "undesirableSequence S { pattern { Place(R, O, F); Pick(R, O, F); }; within 0; }");
  EXPECT_TRUE(has(e, "at least 1")) << e;
  e = ruleDiagnostic(
      "undesirableSequence PutDownForHuman { pattern { Place(R, O, F); Pick(R, O, F); }; }");
  EXPECT_TRUE(has(e, "social rule 'PutDownForHuman' is already defined")) << e;
  e = ruleDiagnostic("humans { CUP1; };");
  EXPECT_TRUE(has(e, "'CUP1' is not an agent")) << e;
  e = ruleDiagnostic("humans { Object; };");
  EXPECT_TRUE(has(e, "type 'Object' does not derive from Agent")) << e;
  e = ruleDiagnostic("wastedTime W { agents { Nobody; }; max 2; }");
  EXPECT_TRUE(has(e, "unknown agent 'Nobody'")) << e;
  e = ruleDiagnostic("wastedTime W { measure waiting; }");
  EXPECT_TRUE(has(e, "needs a bound")) << e;
  e = ruleDiagnostic("wastedTime W { measure sleeping; max 1; }");
  EXPECT_TRUE(has(e, "unknown measure 'sleeping'")) << e;
  e = ruleDiagnostic("effortBalance E { tolerance 10; }");
  EXPECT_TRUE(has(e, "as a percentage")) << e;
  e = ruleDiagnostic("effortBalance E { hard; }");
  EXPECT_TRUE(has(e, "needs a tolerance")) << e;
  e = ruleDiagnostic("effortBalance E { effort { Fly = 1; }; tolerance 10%; }");
  EXPECT_TRUE(has(e, "unknown action 'Fly' in the effort block")) << e;
  e = ruleDiagnostic("effortBalance E { effort { Pick(A) = 1; }; tolerance 10%; }");
  EXPECT_TRUE(has(e, "takes 3 arguments, 1 named")) << e;
  e = ruleDiagnostic("effortBalance E { effort { Pick(A, O, F) = O; }; tolerance 10%; }");
  EXPECT_TRUE(has(e, "an effort must be a number")) << e;
  e = ruleDiagnostic("intricacy I { max 1; links tangled; }");
  EXPECT_TRUE(has(e, "unknown kind of links 'tangled'")) << e;
  e = ruleDiagnostic("intricacy I { max 1; between { PR2; }; }");
  EXPECT_TRUE(has(e, "'between' names two agents")) << e;
  e = ruleDiagnostic("undesirableState S { at end; }");
  EXPECT_TRUE(has(e, "needs a 'condition")) << e;
  e = ruleDiagnostic("undesirableState S { condition { PR2.wings == 2; }; }");
  EXPECT_TRUE(has(e, "no attribute 'wings'")) << e;
  e = ruleDiagnostic("undesirableState S { condition { true; }; at noon; }");
  EXPECT_TRUE(has(e, "expected 'end' or 'every step'")) << e;
  e = ruleDiagnostic("wastedTimes W { max 1; }");
  EXPECT_TRUE(has(e, "expected 'humans', 'wastedTime'")) << e;
  EXPECT_EQ(ruleDiagnostic("socialRules { intricacy I { max 1; hard; } }"), "");  // the wrapper
  // Warnings.
  auto plain = [](const std::string& rules) {
    ModelInput in;
    in.domainText = kPatternDomain;
    in.socialRules.push_back({"rules", rules});
    auto m = compileModel(in, FunctionRegistry());
    return m->warnings.empty() ? std::string() : m->warnings[0].format();
  };
  e = plain("wastedTime W { agents { humans; }; max 1; }");
  EXPECT_TRUE(has(e, "no agent is declared human")) << e;
  e = plain("undesirableSequence S { pattern { Put(Obj X, O, _); Wait(_); }; }");
  EXPECT_TRUE(has(e, "never fits parameter 'X'")) << e;
}

TEST(SocialRules, OverrideErrors) {
  auto m = cleanTable();
  State init(*m);
  auto error = [&](const json& o) {
    try {
      SocialRulesJudge j(*m, init, o);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  auto has = [](const std::string& message, const std::string& part) {
    return message.find(part) != std::string::npos;
  };
  EXPECT_TRUE(has(error({{"disable", {"Nope"}}}), "no rule is named 'Nope'"));
  EXPECT_TRUE(has(error({{"disabled", {"PutDownForHuman"}}}), "unknown key 'disabled'"));
  EXPECT_TRUE(has(error({{"disable", "PutDownForHuman"}}), "list of rule names"));
  EXPECT_TRUE(has(error({{"rules", {{"PutDownForHuman", {{"max", 2}}}}}}), "'max' does not apply"));
  EXPECT_TRUE(
      has(error({{"rules", {{"PutDownForHuman", {{"within", 0}}}}}}), "'within' is a distance"));
  EXPECT_TRUE(
      has(error({{"rules", {{"PutDownForHuman", {{"colour", 0}}}}}}), "unknown setting 'colour'"));
  EXPECT_TRUE(has(error({{"rules", {{"PutDownForHuman", {{"penalty", -1}}}}}}), "non-negative"));
  EXPECT_TRUE(has(error({{"rules", {{"HumanLeftHolding", {{"at", "noon"}}}}}}), "'at' is"));
  EXPECT_TRUE(has(error({{"online", 1}}), "'online' must be"));
  EXPECT_TRUE(has(error(json::array()), "JSON object"));
  EXPECT_EQ(error(nullptr), "");
  EXPECT_EQ(error(json::object()), "");
  // Settings: hard without a penalty gets weight 1; within "any".
  SocialRulesJudge j(*m, init,
                     {{"rules", {{"PutDownForHuman", {{"hard", false}, {"within", "any"}}}}}});
  EXPECT_FALSE(j.rules()[0].hard);
  EXPECT_EQ(j.rules()[0].weight, 1);
  EXPECT_EQ(j.rules()[0].within, -1);
  EXPECT_TRUE(m->socialRules[0].hard);  // the model is not changed
}

TEST(SocialRules, RequestRulesAreCompiledWithTheModel) {
  json o = {{"add", "socialRules { intricacy FewLinks { max 0; hard; } }"},
            {"rules", {{"PutDownForHuman", {{"enabled", false}}}}}};
  ModelInput in;
  in.domainText = readSource("examples/cleantable/cleantable.hatp");
  in.states.push_back({"problem.hatp", readSource("examples/cleantable/problem.hatp")});
  addRequestRules(in, o);
  ASSERT_EQ(in.socialRules.size(), 1u);
  auto m = compileModel(in, FunctionRegistry());
  ASSERT_EQ(m->socialRules.size(), 3u);
  EXPECT_EQ(m->socialRules[2].name, "FewLinks");
  // Without links between the streams, the book cannot reach the shelf (only the human
  // reaches it, only the robot reaches the book): no plan.
  Judged j = judged(*m, "CleanTable(TABLE1)", o);
  EXPECT_EQ(j.result.status, PlanStatus::NoPlan);
  EXPECT_GT(j.judge->counters()[2].rejectedPrefixes, 0u);
  // A list of texts, and a bad one.
  ModelInput two;
  addRequestRules(two, {{"add", {"humans { HUMAN1; };", "intricacy X { max 1; }"}}});
  EXPECT_EQ(two.socialRules.size(), 2u);
  EXPECT_THROW(addRequestRules(two, {{"add", 3}}), std::invalid_argument);
}

// The example of docs/language.md compiles (against the clean table without its own rules).
TEST(SocialRules, DocumentationExampleCompiles) {
  std::string doc = readSource("docs/language.md");
  size_t section = doc.find("## Social rules");
  ASSERT_NE(section, std::string::npos);
  size_t begin = doc.find("```\n", section) + 4, end = doc.find("```", begin);
  std::string rules = doc.substr(begin, end - begin);
  std::string domain = readSource("examples/cleantable/cleantable.hatp");
  domain = domain.substr(0, domain.find("socialRules {"));
  ModelInput in;
  in.domainText = domain;
  in.states.push_back({"problem.hatp", readSource("examples/cleantable/problem.hatp")});
  in.socialRules.push_back({"docs/language.md", rules});
  std::shared_ptr<const Model> m;
  try {
    m = compileModel(in, FunctionRegistry());
  } catch (const DiagnosticError& e) {
    FAIL() << e.diagnostics()[0].format();
  }
  EXPECT_EQ(m->socialRules.size(), 5u);
  EXPECT_TRUE(m->warnings.empty());
  Judged j = judged(*m, "CleanTable(TABLE1)", {{"enable", {"FewLinks"}}});
  ASSERT_TRUE(j.result.plan) << statusName(j.result.status);
}

}  // namespace
}  // namespace hatp::test
