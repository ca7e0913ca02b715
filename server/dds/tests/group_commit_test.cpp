// Group commit (Service::updateGroup, Store::appendUpdates): updates applied together behave
// as if posted one by one, and survive a restart exactly once.
#include <gtest/gtest.h>
#include <unistd.h>

#include <boost/asio/io_context.hpp>
#include <chrono>
#include <filesystem>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <thread>

#include "hatp/server/service.hpp"

using namespace hatp::server;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

const char* kDomain = R"(factdatabase { define entityAttributes Agent { dynamic atom int n; }
X = new Agent; }
HTN { action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; } })";

Response call(Service& s, const std::string& method, const std::string& path, json body = {}) {
  Request r;
  r.method = method;
  r.path = path;
  r.body = body.is_null() ? "" : body.dump();
  Response out;
  s.handle(r, [&](Response x) { out = std::move(x); });
  return out;
}

json setN(int n, const std::string& source, int64_t sourceSeq) {
  return {{"source", source},
          {"source_seq", sourceSeq},
          {"changes", {{{"entity", "X"}, {"attribute", "n"}, {"value", n}}}}};
}

struct Dir {
  fs::path path = fs::temp_directory_path() / ("hatp-group-" + std::to_string(::getpid()));
  Dir() { fs::create_directories(path); }
  ~Dir() { fs::remove_all(path); }
};

}  // namespace

TEST(GroupCommit, AppliesInOrderDeduplicatesAndPersistsOnce) {
  Dir dir;
  std::string db = (dir.path / "hatpd.sqlite").string();
  std::string sid;
  {
    boost::asio::io_context io;
    Service s(io, openSqliteStore(db), ServiceConfig{});
    Response d = call(s, "POST", "/v1/domains", {{"name", "counter"}, {"source", kDomain}});
    ASSERT_EQ(d.status, 201) << d.body.dump();
    Response ss = call(s, "POST", "/v1/sessions", {{"domain", d.body["id"]}});
    ASSERT_EQ(ss.status, 201) << ss.body.dump();
    sid = ss.body["id"];
    // 1, 2, a duplicate of 2, a bad one, 3 from another source: in that order.
    json bad = {{"changes", {{{"entity", "NOPE"}, {"attribute", "n"}, {"value", 1}}}}};
    std::vector<Response> rs = s.updateGroup(
        sid, {setN(1, "a", 1), setN(2, "a", 2), setN(9, "a", 2), bad, setN(3, "b", 1)});
    ASSERT_EQ(rs.size(), 5u);
    EXPECT_EQ(rs[0].body["seq"], 1);
    EXPECT_EQ(rs[1].body["seq"], 2);
    EXPECT_EQ(rs[2].body["applied"], false);
    EXPECT_EQ(rs[2].body["last_source_seq"], 2);
    EXPECT_EQ(rs[3].status, 400);
    EXPECT_EQ(rs[3].body["error"]["details"]["path"], "/changes/0");
    EXPECT_EQ(rs[4].body["seq"], 3);
    Response g = call(s, "GET", "/v1/sessions/" + sid);
    EXPECT_EQ(g.body["seq"], 3);
    EXPECT_EQ(g.body["world"]["X"]["n"], 3);
    // The same group again (a re-delivery) changes nothing.
    rs = s.updateGroup(sid, {setN(1, "a", 1), setN(2, "a", 2)});
    EXPECT_EQ(rs[0].body["applied"], false);
    EXPECT_EQ(rs[1].body["applied"], false);
  }
  boost::asio::io_context io;
  Service s(io, openSqliteStore(db), ServiceConfig{});
  s.recover();
  Response g = call(s, "GET", "/v1/sessions/" + sid);
  EXPECT_EQ(g.body["seq"], 3);
  EXPECT_EQ(g.body["world"]["X"]["n"], 3);
  // The per-source numbers came back from the journal.
  std::vector<Response> rs = s.updateGroup(sid, {setN(7, "a", 2), setN(8, "a", 3)});
  EXPECT_EQ(rs[0].body["applied"], false);
  EXPECT_EQ(rs[1].body["seq"], 4);
}

TEST(GroupCommit, UnknownSessionAnswersEach) {
  boost::asio::io_context io;
  Service s(io, openMemoryStore(), ServiceConfig{});
  std::vector<Response> rs = s.updateGroup("s99", {setN(1, "a", 1), setN(2, "a", 2)});
  ASSERT_EQ(rs.size(), 2u);
  EXPECT_EQ(rs[0].status, 404);
  EXPECT_EQ(rs[1].status, 404);
}

namespace {

// step needs X.ok: setting it false breaks the plan [step], true repairs it; from a broken
// world the plan is [fix, step], which the repaired world does not break.
const char* kGate =
    R"(factdatabase { define entityAttributes Agent { dynamic atom int n; dynamic atom bool ok; }
X = new Agent; X.ok = true; }
HTN {
  action fix(Agent X) { preconditions {}; effects { X.ok = true; }; }
  action step(Agent X) { preconditions { X.ok == true; }; effects { X.n = X.n + 1; }; }
  method Do(Agent X) {
    { preconditions { X.ok == true; }; subtasks { 1: step(X); }; }
    { preconditions { X.ok == false; }; subtasks { 1: fix(X); 2: step(X) > 1; }; }
  }
})";

json setOk(bool v, int64_t sourceSeq) {
  return {{"source", "tracker"},
          {"source_seq", sourceSeq},
          {"changes", {{{"entity", "X"}, {"attribute", "ok"}, {"value", v}}}}};
}

// A session of kGate executing the plan for "Do(X)"; its event types (as they are published).
struct Gate {
  boost::asio::io_context io;
  Service s{io, openMemoryStore(), ServiceConfig{}};
  std::string sid;
  std::mutex mutex;
  std::vector<std::string> types;
  std::vector<json> data;
  Gate() {
    Response d = call(s, "POST", "/v1/domains", {{"name", "gate"}, {"source", kGate}});
    EXPECT_EQ(d.status, 201) << d.body.dump();
    sid = call(s, "POST", "/v1/sessions", {{"domain", d.body["id"]}}).body["id"];
    std::vector<Event> backlog;
    s.events(sid)->subscribe(
        0,
        [this](const Event& e) {
          std::lock_guard lock(mutex);
          types.push_back(e.type);
          data.push_back(e.data);
        },
        backlog);
    Response p = call(s, "POST", "/v1/sessions/" + sid + "/execute", {{"goal", "Do(X)"}});
    EXPECT_EQ(p.status, 202) << p.body.dump();
    waitFor("plan_found", 1);
  }
  size_t count(const std::string& type) {
    std::lock_guard lock(mutex);
    return std::count(types.begin(), types.end(), type);
  }
  void waitFor(const std::string& type, size_t n) {
    for (int i = 0; i < 500 && count(type) < n; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    ASSERT_GE(count(type), n) << type;
  }
  // The updates, invalidations and replans queued, in order (the worker's own events come
  // whenever it runs).
  std::vector<std::string> outcome() {
    std::lock_guard lock(mutex);
    std::vector<std::string> out;
    for (const auto& t : types)
      if (t == "update_applied" || t == "plan_invalidated" || t == "plan_queued") out.push_back(t);
    out.erase(out.begin(), std::find(out.begin(), out.end(), "update_applied"));
    return out;
  }
};

}  // namespace

// "Break then repair" in one group: the plan is checked after each update, as when they come
// one by one, so the break invalidates the plan and a new version is planned from the world
// the break left (the repair arrives while it is planned and does not break it).
TEST(GroupCommit, BreakThenRepairReplansLikeOneByOne) {
  Gate one, group;
  ASSERT_EQ(call(one.s, "POST", "/v1/sessions/" + one.sid + "/updates", setOk(false, 1)).status,
            200);
  ASSERT_EQ(call(one.s, "POST", "/v1/sessions/" + one.sid + "/updates", setOk(true, 2)).status,
            200);
  std::vector<Response> rs = group.s.updateGroup(group.sid, {setOk(false, 1), setOk(true, 2)});
  ASSERT_EQ(rs.size(), 2u);
  EXPECT_EQ(rs[0].body["seq"], 1);
  EXPECT_EQ(rs[1].body["seq"], 2);
  for (Gate* g : {&one, &group}) {
    g->waitFor("plan_found", 2);
    g->waitFor("replanned", 1);
    EXPECT_EQ(g->count("plan_invalidated"), 1u);
    Response sess = call(g->s, "GET", "/v1/sessions/" + g->sid);
    EXPECT_EQ(sess.body["current_plan"]["version"], 2) << sess.body.dump();
    EXPECT_EQ(sess.body["current_plan"]["invalid"], false);
    EXPECT_EQ(sess.body["world"]["X"]["ok"], true);
  }
  // Same events in the same order: the invalidation (and the replan's queueing) right after
  // the update that broke the plan.
  std::vector<std::string> expected = {"update_applied", "plan_invalidated", "plan_queued",
                                       "update_applied"};
  std::vector<std::string> a = one.outcome(), b = group.outcome();
  ASSERT_GE(a.size(), 4u);
  ASSERT_GE(b.size(), 4u);
  EXPECT_EQ(std::vector<std::string>(a.begin(), a.begin() + 4), expected);
  EXPECT_EQ(std::vector<std::string>(b.begin(), b.begin() + 4), expected);
  {
    std::lock_guard lock(group.mutex);
    auto it = std::find(group.types.begin(), group.types.end(), "plan_invalidated");
    EXPECT_EQ(group.data[it - group.types.begin()]["reason"],
              "action 0 (step) no longer applicable in the world");
  }
}

// Issue 16, defect 3 ("once a stale source_seq was applied"): whatever the order in which
// samples arrive, how they are grouped, and whether they come over DDS (groups) or HTTP (one
// by one), each (source, source_seq) is applied at most once and a source's applied numbers
// only increase.
TEST(GroupCommit, SourceSeqAppliedAtMostOnceInAnyOrder) {
  std::mt19937 rng(16);
  for (int trial = 0; trial < 200; ++trial) {
    boost::asio::io_context io;
    Service s(io, openMemoryStore(), ServiceConfig{});
    Response d = call(s, "POST", "/v1/domains", {{"name", "counter"}, {"source", kDomain}});
    ASSERT_EQ(d.status, 201) << d.body.dump();
    std::string sid = call(s, "POST", "/v1/sessions", {{"domain", d.body["id"]}}).body["id"];
    // Numbers 1..8 of two sources, each delivered one to three times, shuffled.
    std::vector<std::pair<std::string, int>> deliveries;
    for (const char* source : {"a", "b"})
      for (int n = 1; n <= 8; ++n)
        for (int k = std::uniform_int_distribution<int>(1, 3)(rng); k > 0; --k)
          deliveries.emplace_back(source, n);
    std::shuffle(deliveries.begin(), deliveries.end(), rng);
    std::map<std::string, int> lastApplied;
    std::set<std::pair<std::string, int>> applied;
    int appliedCount = 0;
    auto check = [&](const std::pair<std::string, int>& del, const Response& r) {
      ASSERT_EQ(r.status, 200) << r.body.dump();
      if (!r.body.value("applied", false)) {
        EXPECT_GE(lastApplied[del.first], del.second) << "refused a fresh number";
        return;
      }
      EXPECT_TRUE(applied.insert(del).second) << del.first << " " << del.second << " twice";
      EXPECT_GT(del.second, lastApplied[del.first]) << "stale number applied";
      lastApplied[del.first] = del.second;
      ++appliedCount;
    };
    size_t i = 0;
    while (i < deliveries.size()) {
      size_t n =
          std::min(deliveries.size() - i, size_t(std::uniform_int_distribution<int>(1, 5)(rng)));
      if (n == 1 && rng() % 2) {  // one by one over HTTP
        Response r = call(s, "POST", "/v1/sessions/" + sid + "/updates",
                          setN(deliveries[i].second, deliveries[i].first, deliveries[i].second));
        check(deliveries[i], r);
      } else {
        std::vector<json> bodies;
        for (size_t k = i; k < i + n; ++k)
          bodies.push_back(setN(deliveries[k].second, deliveries[k].first, deliveries[k].second));
        std::vector<Response> rs = s.updateGroup(sid, bodies);
        ASSERT_EQ(rs.size(), n);
        for (size_t k = 0; k < n; ++k) check(deliveries[i + k], rs[k]);
      }
      i += n;
    }
    Response g = call(s, "GET", "/v1/sessions/" + sid);
    EXPECT_EQ(g.body["seq"], appliedCount);
    if (HasFailure()) FAIL() << "trial " << trial;
  }
}

namespace {

// The memory store, with journal writes that fail on demand (a full disk, say).
class FlakyJournal : public Store {
 public:
  std::atomic<bool> failing{false};
  void putDomain(const StoredDomain& d) override { inner_->putDomain(d); }
  bool deleteDomain(const std::string& id) override { return inner_->deleteDomain(id); }
  std::vector<StoredDomain> domains() override { return inner_->domains(); }
  void putSession(const StoredSession& s) override { inner_->putSession(s); }
  bool deleteSession(const std::string& id) override { return inner_->deleteSession(id); }
  std::vector<StoredSession> sessions() override { return inner_->sessions(); }
  bool appendUpdate(const StoredUpdate& u) override {
    if (failing) throw StoreError("appendUpdate: disk full (test)");
    return inner_->appendUpdate(u);
  }
  std::vector<StoredUpdate> updates(const std::string& id, int64_t after) override {
    return inner_->updates(id, after);
  }
  int64_t lastSeq(const std::string& id) override { return inner_->lastSeq(id); }
  void putPlan(const StoredPlan& p) override { inner_->putPlan(p); }
  std::optional<StoredPlan> plan(const std::string& id) override { return inner_->plan(id); }
  std::vector<StoredPlan> plans(const std::string& id) override { return inner_->plans(id); }
  uint64_t idCeiling() override { return inner_->idCeiling(); }
  void raiseIdCeiling(uint64_t c) override { inner_->raiseIdCeiling(c); }

 private:
  std::unique_ptr<Store> inner_ = openMemoryStore();
};

}  // namespace

// A journal write that fails undoes the updates it was to keep, whichever way they came (a
// group, the HTTP route): world, sequence numbers, per-source numbers, and the plan check's
// verdict (the break would have invalidated the plan). Nothing is announced; the same updates
// delivered again once the journal works are applied as new.
TEST(GroupCommit, JournalFailureChangesNothing) {
  boost::asio::io_context io;
  auto owned = std::make_unique<FlakyJournal>();
  FlakyJournal& journal = *owned;
  Service s(io, std::move(owned), ServiceConfig{});
  Response d = call(s, "POST", "/v1/domains", {{"name", "gate"}, {"source", kGate}});
  ASSERT_EQ(d.status, 201) << d.body.dump();
  std::string sid = call(s, "POST", "/v1/sessions", {{"domain", d.body["id"]}}).body["id"];
  std::mutex mutex;
  std::vector<std::string> types;
  std::vector<Event> backlog;
  s.events(sid)->subscribe(
      0,
      [&](const Event& e) {
        std::lock_guard lock(mutex);
        types.push_back(e.type);
      },
      backlog);
  auto count = [&](const std::string& type) {
    std::lock_guard lock(mutex);
    return std::count(types.begin(), types.end(), type);
  };
  ASSERT_EQ(call(s, "POST", "/v1/sessions/" + sid + "/execute", {{"goal", "Do(X)"}}).status, 202);
  for (int i = 0; i < 500 && count("plan_found") < 1; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(count("plan_found"), 1);

  journal.failing = true;
  std::vector<Response> rs = s.updateGroup(sid, {setOk(false, 1), setOk(false, 2)});
  ASSERT_EQ(rs.size(), 2u);
  for (const Response& r : rs) {
    EXPECT_EQ(r.status, 500) << r.body.dump();
    EXPECT_EQ(r.body["error"]["code"], "storage_error");
  }
  Response http = call(s, "POST", "/v1/sessions/" + sid + "/updates", setOk(false, 3));
  EXPECT_EQ(http.status, 500) << http.body.dump();
  Response g = call(s, "GET", "/v1/sessions/" + sid);
  EXPECT_EQ(g.body["seq"], 0);
  EXPECT_EQ(g.body["world"]["X"]["ok"], true);
  EXPECT_EQ(g.body["current_plan"]["invalid"], false) << g.body.dump();
  EXPECT_EQ(count("update_applied"), 0);
  EXPECT_EQ(count("plan_invalidated"), 0);

  journal.failing = false;
  rs = s.updateGroup(sid, {setOk(false, 1)});
  ASSERT_EQ(rs[0].status, 200) << rs[0].body.dump();
  EXPECT_EQ(rs[0].body["applied"], true) << rs[0].body.dump();
  EXPECT_EQ(rs[0].body["seq"], 1);
  g = call(s, "GET", "/v1/sessions/" + sid);
  EXPECT_EQ(g.body["world"]["X"]["ok"], false);
  // Announced before updateGroup returns (the replacement may already be current).
  EXPECT_EQ(count("plan_invalidated"), 1);
}
