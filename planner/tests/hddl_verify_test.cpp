// IPC plans read back and checked by the project's verifier (valid plans pass, corrupted ones
// fail with a message), and the search techniques for recursive HDDL domains (loop check,
// repeated-ancestor pruning, failure cache, indexed bindings) measured on small problems.
#include "hatp/hddl_verify.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "hatp/hddl.hpp"
#include "hatp/plan_io.hpp"
#include "hatp/search.hpp"

namespace hatp {
namespace {

std::string readText(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::filesystem::path dataDir() { return std::filesystem::path(HATP_SOURCE_DIR) / "planner/tests/hddl"; }

HddlProblem loadLoops(const std::string& problem) {
  HddlInput in;
  in.domainName = "loops-domain.hddl";
  in.domainText = readText(dataDir() / "loops-domain.hddl");
  in.problemName = problem;
  in.problemText = readText(dataDir() / problem);
  return compileHddl(in);
}

SearchResult run(const HddlProblem& p, SearchOptions o) {
  State state(*p.model);
  if (!o.nodeLimit) o.nodeLimit = 2'000'000;
  return search(*p.model, state, p.goal, o);
}

SearchOptions plain() {
  SearchOptions o;
  o.mode = SearchMode::First;
  o.loopCheck = false;
  o.pruneRepeatedAncestors = false;
  o.failureCacheEntries = 0;
  o.depthLimit = 200;
  return o;
}

SearchOptions hddlDefaults() {
  SearchOptions o;
  applyHddlSearchDefaults(o);
  o.depthLimit = 200;
  return o;
}

std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  std::string l;
  while (std::getline(in, l)) out.push_back(l);
  return out;
}

std::string join(const std::vector<std::string>& ls) {
  std::string s;
  for (const auto& l : ls) s += l + "\n";
  return s;
}

// ------------------------------------------------------------------ search techniques

TEST(HddlSearch, LoopCheckEndsCyclesOfTailRecursion) {
  HddlProblem p = loadLoops("loops-nogo.hddl");
  // Without it, go(e) moves back and forth until the depth bound (or the node limit).
  SearchOptions none = plain();
  none.depthLimit = 30;
  none.nodeLimit = 100000;
  SearchResult without = run(p, none);
  EXPECT_EQ(without.status, PlanStatus::LimitNoPlan);
  SearchOptions o = plain();
  o.loopCheck = true;
  SearchResult with = run(p, o);
  EXPECT_EQ(with.status, PlanStatus::NoPlan) << with.stats.nodes << " nodes";
  EXPECT_FALSE(with.stats.depthBoundHit);
  EXPECT_GT(with.stats.loopPrunes, 0u);
}

TEST(HddlSearch, LoopCheckFindsThePlanBeyondTheCycles) {
  HddlProblem p = loadLoops("loops-go.hddl");
  SearchOptions o = plain();
  o.loopCheck = true;
  o.depthLimit = 10000;
  SearchResult r = run(p, o);
  ASSERT_EQ(r.status, PlanStatus::First);
  ASSERT_TRUE(r.plan);
  std::string ipc = planToIpc(*p.model, *r.plan);
  VerifyResult v = verifyIpcPlan(*p.model, p.goal, ipc);
  EXPECT_TRUE(v.valid) << v.violation << "\n" << ipc;
  EXPECT_NE(ipc.find("move c d"), std::string::npos) << ipc;
}

TEST(HddlSearch, RepeatedAncestorPruningEndsLeftRecursion) {
  HddlProblem p = loadLoops("loops-reach.hddl");
  // reach(d) -> reach(c) -> reach(b) -> reach(a) -> reach(b) ...: the continuation grows, so
  // the loop check never sees a repeat; the state does not change.
  SearchOptions loopOnly = plain();
  loopOnly.loopCheck = true;
  // Only the depth bound ends the descent (a plan is found after it, as a limited answer).
  SearchResult without = run(p, loopOnly);
  EXPECT_TRUE(without.stats.depthBoundHit);
  EXPECT_NE(without.status, PlanStatus::First);
  SearchResult with = run(p, hddlDefaults());
  ASSERT_EQ(with.status, PlanStatus::First) << statusName(with.status);
  EXPECT_FALSE(with.stats.depthBoundHit);
  EXPECT_GT(with.stats.ancestorPrunes, 0u);
  EXPECT_LT(with.stats.nodes, without.stats.nodes);
  VerifyResult v = verifyIpcPlan(*p.model, p.goal, planToIpc(*p.model, *with.plan));
  EXPECT_TRUE(v.valid) << v.violation;
  EXPECT_EQ(v.actions, 3u);  // a -> b -> c -> d
}

TEST(HddlSearch, FailureCacheKeepsTheFirstPlanAndSavesNodes) {
  HddlProblem p = loadLoops("loops-tour.hddl");
  SearchOptions noCache = hddlDefaults();
  noCache.failureCacheEntries = 0;
  SearchResult a = run(p, noCache);
  SearchResult b = run(p, hddlDefaults());
  ASSERT_TRUE(a.plan && b.plan);
  // The cache prunes failed subtrees only: depth first finds the same first plan.
  EXPECT_EQ(planToIpc(*p.model, *a.plan), planToIpc(*p.model, *b.plan));
  EXPECT_LE(b.stats.nodes, a.stats.nodes);
}

TEST(HddlSearch, IndexedBindingsChangeNothingButTheWork) {
  for (const char* problem : {"loops-go.hddl", "loops-reach.hddl", "loops-tour.hddl"}) {
    HddlProblem p = loadLoops(problem);
    SearchOptions scan = hddlDefaults();
    scan.indexedBindings = false;
    SearchResult a = run(p, scan), b = run(p, hddlDefaults());
    ASSERT_TRUE(a.plan && b.plan) << problem;
    EXPECT_EQ(planToIpc(*p.model, *a.plan), planToIpc(*p.model, *b.plan)) << problem;
    EXPECT_EQ(a.stats.nodes, b.stats.nodes) << problem;
  }
}

// ------------------------------------------------------------------ IPC plans verified

class IpcPlanCheck : public ::testing::Test {
 protected:
  void SetUp() override {
    p_ = loadLoops("loops-tour.hddl");
    SearchResult r = run(p_, hddlDefaults());
    ASSERT_TRUE(r.plan);
    ipc_ = planToIpc(*p_.model, *r.plan);
  }
  VerifyResult check(const std::string& text) { return verifyIpcPlan(*p_.model, p_.goal, text); }
  HddlProblem p_;
  std::string ipc_;
};

TEST_F(IpcPlanCheck, ThePlannersPlanIsValid) {
  VerifyResult v = check(ipc_);
  EXPECT_TRUE(v.valid) << v.violation << "\n" << ipc_;
  // The witness ?w of tour-both is not in the plan: the verifier found one.
  EXPECT_NE(ipc_.find("-> tour-both"), std::string::npos) << ipc_;
  // Text around the plan and blank lines are ignored.
  EXPECT_TRUE(check("planner output\n\n" + ipc_ + "\ntrailing text\n").valid);
}

TEST_F(IpcPlanCheck, WrongMethodFails) {
  // A decomposition of go by go-there (no subtasks) where go-step was used.
  auto ls = lines(ipc_);
  bool changed = false;
  for (auto& l : ls) {
    auto at = l.find("-> go-step");
    if (at != std::string::npos && !changed) {
      l = l.substr(0, at) + "-> go-there";
      changed = true;
    }
  }
  ASSERT_TRUE(changed) << ipc_;
  VerifyResult v = check(join(ls));
  EXPECT_FALSE(v.valid);
  EXPECT_NE(v.violation.find("go"), std::string::npos) << v.violation;
}

TEST_F(IpcPlanCheck, UnknownMethodFailsWithTheLine) {
  auto ls = lines(ipc_);
  for (auto& l : ls)
    if (auto at = l.find("-> tour-both"); at != std::string::npos) l.replace(at, 12, "-> tour-all");
  VerifyResult v = check(join(ls));
  EXPECT_FALSE(v.valid);
  EXPECT_NE(v.violation.find("line "), std::string::npos) << v.violation;
  EXPECT_NE(v.violation.find("no method 'tour-all'"), std::string::npos) << v.violation;
}

TEST_F(IpcPlanCheck, WrongOrderFails) {
  // Swap the first two action lines: the tree's order no longer matches the plan's.
  auto ls = lines(ipc_);
  ASSERT_GT(ls.size(), 3u);
  std::swap(ls[1], ls[2]);
  VerifyResult v = check(join(ls));
  EXPECT_FALSE(v.valid);
  EXPECT_FALSE(v.violation.empty());
}

TEST_F(IpcPlanCheck, MissingActionFails) {
  // Drop a mark action and its reference: the tour's method is then incomplete.
  auto ls = lines(ipc_);
  std::string id;
  std::vector<std::string> kept;
  for (const auto& l : ls) {
    if (id.empty() && l.find(" mark ") != std::string::npos) {
      id = l.substr(0, l.find(' '));
      continue;
    }
    kept.push_back(l);
  }
  ASSERT_FALSE(id.empty()) << ipc_;
  for (auto& l : kept)
    if (l.find("-> tour-both") != std::string::npos) {
      std::string needle = " " + id;
      size_t at = l.rfind(needle);
      while (at != std::string::npos && at + needle.size() < l.size() && l[at + needle.size()] != ' ')
        at = l.rfind(needle, at - 1);
      ASSERT_NE(at, std::string::npos) << l;
      l.erase(at, needle.size());
    }
  VerifyResult v = check(join(kept));
  EXPECT_FALSE(v.valid);
  EXPECT_NE(v.violation.find("children"), std::string::npos) << v.violation;
}

TEST_F(IpcPlanCheck, StateGoalIsChecked) {
  // Without the last mark, visited(a) does not hold at the end: the hidden goal check fails.
  auto ls = lines(ipc_);
  std::string lastMark;
  for (const auto& l : ls)
    if (l.find(" mark ") != std::string::npos && l.find("->") == std::string::npos) lastMark = l;
  ASSERT_FALSE(lastMark.empty());
  // Replace the last mark by a second mark of the first place: a precondition fails.
  std::string firstMark;
  for (const auto& l : ls)
    if (l.find(" mark ") != std::string::npos && l.find("->") == std::string::npos) {
      firstMark = l;
      break;
    }
  for (auto& l : ls)
    if (l == lastMark) l = lastMark.substr(0, lastMark.find(' ')) + firstMark.substr(firstMark.find(' '));
  VerifyResult v = check(join(ls));
  EXPECT_FALSE(v.valid);
}

TEST_F(IpcPlanCheck, MalformedTextFailsWithAMessage) {
  for (const std::string& text :
       {std::string(""), std::string("==>\n0 move b c\n"), std::string("==>\nroot\n<==\n"),
        std::string("==>\nx move b c\nroot 0\n<==\n"), std::string("==>\n0 fly b c\nroot 0\n<==\n"),
        std::string("==>\n0 move b\nroot 0\n<==\n"), std::string("==>\n0 move b c\nroot 7\n<==\n"),
        std::string("==>\n0 move b c\n0 move c d\nroot 0\n<==\n"),
        std::string("==>\nroot 1\n1 tour c a -> tour-both 9\n<==\n"),
        std::string("==>\nroot 1\n1 move c a -> tour-both\n<==\n"),
        std::string("==>\nroot 1\n1 tour c -> tour-both\n<==\n"), std::string("==>\nroot 1 2\n<==\n"),
        // A step used twice, and a decomposition that contains itself (no endless replay).
        std::string("==>\n0 move b c\nroot 0 0\n<==\n"),
        std::string("==>\n0 move c d\nroot 1\n1 reach d -> reach-via 1 0\n<==\n")}) {
    VerifyResult v = check(text);
    EXPECT_FALSE(v.valid) << text;
    EXPECT_FALSE(v.violation.empty()) << text;
  }
}

TEST(HddlVerifyJson, ANodeThatContainsItselfIsRejected) {
  HddlProblem p = loadLoops("loops-go.hddl");
  SearchResult r = run(p, hddlDefaults());
  ASSERT_TRUE(r.plan);
  nlohmann::json j = planToJson(*p.model, *r.plan);
  State initial(*p.model);
  ASSERT_TRUE(verifyPlan(*p.model, initial, p.goal, j).valid);
  // The root go(d) decomposes into move and go(d) again: point that child at the root itself.
  auto& nodes = j["tree"]["nodes"];
  uint64_t root = j["tree"]["roots"][0].get<uint64_t>();
  bool changed = false;
  for (auto& n : nodes)
    if (n["id"].get<uint64_t>() == root && n["children"].size() == 2) {
      n["children"][1] = root;
      changed = true;
    }
  ASSERT_TRUE(changed) << j.dump();
  VerifyResult v = verifyPlan(*p.model, initial, p.goal, j);
  EXPECT_FALSE(v.valid);
  EXPECT_NE(v.violation.find("used twice"), std::string::npos) << v.violation;
}

// ------------------------------------------------------------------ IPC 2020 problems

TEST(HddlIpcPlans, ProblemsOfTheTrackVerifyThroughTheirIpcText) {
  std::filesystem::path dir;
  if (const char* env = std::getenv("HATP_IPC2020_DIR"))
    dir = env;
  else
    dir = std::filesystem::path(HATP_SOURCE_DIR) / ".." / "shared" / "benchmarks" / "ipc2020-total-order";
  if (!std::filesystem::is_directory(dir)) GTEST_SKIP() << dir << " is not there";
  // The recursive domains the techniques are for, and one with a parameterised :htn.
  for (const auto& [domain, problem] :
       std::vector<std::pair<std::string, std::string>>{{"Transport", "pfile03.hddl"},
                                                        {"Hiking", "p01.hddl"},
                                                        {"Satellite-GTOHP", "p01.hddl"},
                                                        {"Logistics-Learned-ECAI-16", "probLOGISTICS-04-0.hddl"},
                                                        {"Woodworking", "01--p01-complete.hddl"}}) {
    HddlInput in;
    in.domainName = (dir / domain / "domain.hddl").string();
    in.domainText = readText(dir / domain / "domain.hddl");
    in.problemName = (dir / domain / problem).string();
    in.problemText = readText(dir / domain / problem);
    HddlProblem p = compileHddl(in);
    SearchOptions o = hddlDefaults();
    o.depthLimit = 100000;
    o.timeLimit = std::chrono::milliseconds(20000);
    SearchResult r = run(p, o);
    ASSERT_TRUE(r.plan) << domain << ": " << statusName(r.status);
    VerifyResult v = verifyIpcPlan(*p.model, p.goal, planToIpc(*p.model, *r.plan));
    EXPECT_TRUE(v.valid) << domain << ": " << v.violation;
  }
}

}  // namespace
}  // namespace hatp
