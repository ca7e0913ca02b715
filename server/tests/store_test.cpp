// Tests of the Store implementations: the shared semantics run against the memory, the SQLite
// and the PostgreSQL store (a real server, pg_test_server.hpp); persistence, crash safety
// (kill -9) and file handling against SQLite, then against PostgreSQL.
#include "hatp/server/store.hpp"

#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <numeric>
#include <ostream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "hatp/server/pg_store.hpp"
#include "pg_test_server.hpp"

namespace hatp::server {

// Printers for readable failure messages.
std::ostream& operator<<(std::ostream& os, const StoredDomain& d) {
  return os << "domain{" << d.id << ", " << d.name << ", " << d.source.size() << " bytes, "
            << d.createdMs << "}";
}
std::ostream& operator<<(std::ostream& os, const StoredSession& s) {
  return os << "session{" << s.id << ", " << s.domainId << ", " << s.spec.dump() << ", "
            << s.createdMs << "}";
}
std::ostream& operator<<(std::ostream& os, const StoredUpdate& u) {
  return os << "update{" << u.sessionId << ", " << u.seq << ", " << u.body.dump().substr(0, 80)
            << ", " << u.receivedMs << "}";
}
std::ostream& operator<<(std::ostream& os, const StoredPlan& p) {
  return os << "plan{" << p.id << ", " << p.sessionId << ", " << p.record.dump().substr(0, 80)
            << ", " << p.updatedMs << "}";
}

namespace {

using nlohmann::json;
using namespace std::string_literals;

bool same(const StoredDomain& a, const StoredDomain& b) {
  return a.id == b.id && a.name == b.name && a.source == b.source && a.createdMs == b.createdMs;
}
bool same(const StoredSession& a, const StoredSession& b) {
  return a.id == b.id && a.domainId == b.domainId && a.spec == b.spec && a.createdMs == b.createdMs;
}
bool same(const StoredUpdate& a, const StoredUpdate& b) {
  return a.sessionId == b.sessionId && a.seq == b.seq && a.body == b.body &&
         a.receivedMs == b.receivedMs;
}
bool same(const StoredPlan& a, const StoredPlan& b) {
  return a.id == b.id && a.sessionId == b.sessionId && a.record == b.record &&
         a.updatedMs == b.updatedMs;
}

template <typename T>
::testing::AssertionResult sameList(const std::vector<T>& actual, const std::vector<T>& expected) {
  if (actual.size() != expected.size())
    return ::testing::AssertionFailure()
           << "got " << actual.size() << " records, expected " << expected.size();
  for (size_t i = 0; i < actual.size(); ++i)
    if (!same(actual[i], expected[i]))
      return ::testing::AssertionFailure()
             << "record " << i << ": got " << actual[i] << ", expected " << expected[i];
  return ::testing::AssertionSuccess();
}

std::vector<int64_t> seqs(const std::vector<StoredUpdate>& us) {
  std::vector<int64_t> out;
  for (const auto& u : us) out.push_back(u.seq);
  return out;
}

// A fresh directory, removed with its contents at the end.
class TempDir {
 public:
  TempDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "hatp-store-XXXXXX").string();
    if (!mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp failed");
    path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

StoredUpdate update(const std::string& session, int64_t seq, json body = nullptr) {
  if (body.is_null()) body = {{"seq", seq}, {"kind", "fact"}};
  return {session, seq, std::move(body), 1000 + seq % 1000000};
}

// ---------------------------------------------------------------------------------------------
// Shared semantics, run against both stores.

enum class Backend { Memory, Sqlite, Postgres };

struct StoreKind {
  const char* name;
  Backend backend;
};

void PrintTo(const StoreKind& k, std::ostream* os) {
  *os << k.name;
}

class StoreTest : public ::testing::TestWithParam<StoreKind> {
 protected:
  void SetUp() override {
    if (GetParam().backend == Backend::Postgres) {
      HATP_REQUIRE_PG();
      schema_ = std::make_unique<testing::PgSchema>();
    }
    store_ = open();
  }
  std::unique_ptr<Store> open() {
    switch (GetParam().backend) {
      case Backend::Sqlite:
        return openSqliteStore(dir_.path() + "/hatp.db");
      case Backend::Postgres:
        return openPostgresStore(schema_->url());
      case Backend::Memory:
        break;
    }
    return openMemoryStore();
  }
  TempDir dir_;
  std::unique_ptr<testing::PgSchema> schema_;  // outlives the store (declared first)
  std::unique_ptr<Store> store_;
};

INSTANTIATE_TEST_SUITE_P(Stores, StoreTest,
                         ::testing::Values(StoreKind{"Memory", Backend::Memory},
                                           StoreKind{"Sqlite", Backend::Sqlite},
                                           StoreKind{"Postgres", Backend::Postgres}),
                         [](const auto& p) { return std::string(p.param.name); });

TEST_P(StoreTest, StartsEmpty) {
  EXPECT_TRUE(store_->domains().empty());
  EXPECT_TRUE(store_->sessions().empty());
  EXPECT_TRUE(store_->updates("s", 0).empty());
  EXPECT_EQ(store_->lastSeq("s"), 0);
  EXPECT_FALSE(store_->plan("p").has_value());
  EXPECT_TRUE(store_->plans("s").empty());
  EXPECT_TRUE(store_->plans("").empty());
}

TEST_P(StoreTest, DomainsPutReplaceDeleteKeepCreationOrder) {
  StoredDomain a{"dom-b", "Blocks", "(domain b)", 30};
  StoredDomain b{"dom-a", "Assembly", "(domain a)", 10};  // ids not in creation order
  StoredDomain c{"dom-c", "Cleaning", "(domain c)", 20};  // nor are the timestamps
  store_->putDomain(a);
  store_->putDomain(b);
  store_->putDomain(c);
  EXPECT_TRUE(sameList(store_->domains(), {a, b, c}));

  // A replacement changes every field but keeps the record's place.
  StoredDomain b2{"dom-a", "Assembly v2", "(domain a2)", 99};
  store_->putDomain(b2);
  EXPECT_TRUE(sameList(store_->domains(), {a, b2, c}));

  EXPECT_TRUE(store_->deleteDomain("dom-a"));
  EXPECT_FALSE(store_->deleteDomain("dom-a"));
  EXPECT_FALSE(store_->deleteDomain("missing"));
  EXPECT_TRUE(sameList(store_->domains(), {a, c}));

  // Re-created after deletion: a new record, so it goes last.
  store_->putDomain(b);
  EXPECT_TRUE(sameList(store_->domains(), {a, c, b}));
  // Deleting the last one and adding another still lists in creation order.
  EXPECT_TRUE(store_->deleteDomain("dom-a"));
  StoredDomain d{"dom-d", "D", "", 0};
  store_->putDomain(d);
  EXPECT_TRUE(sameList(store_->domains(), {a, c, d}));
}

TEST_P(StoreTest, DomainSourceKeepsEveryByte) {
  std::string source = "(domain \"caf\xc3\xa9\" \xe2\x86\x92 \xf0\x9f\xa4\x96)\n";
  source += "nul:\0:end"s;
  source += std::string(300000, 'x');
  StoredDomain d{"d", "n\xc3\xa4me", source, 1};
  store_->putDomain(d);
  ASSERT_EQ(store_->domains().size(), 1u);
  EXPECT_TRUE(same(store_->domains()[0], d));
}

TEST_P(StoreTest, SessionsPutReplaceDeleteKeepCreationOrder) {
  StoredSession s1{"s1", "dom", {{"state", "(at r1 l1)"}, {"agents", {"r1", "h1"}}}, 5};
  StoredSession s2{"s2", "dom", {{"state", ""}}, 4};
  StoredSession s3{"s3", "other", json::object(), 6};
  store_->putSession(s1);
  store_->putSession(s2);
  store_->putSession(s3);
  EXPECT_TRUE(sameList(store_->sessions(), {s1, s2, s3}));

  StoredSession s1b{"s1", "dom2", {{"state", "(at r1 l2)"}}, 7};
  store_->putSession(s1b);
  EXPECT_TRUE(sameList(store_->sessions(), {s1b, s2, s3}));

  EXPECT_TRUE(store_->deleteSession("s2"));
  EXPECT_FALSE(store_->deleteSession("s2"));
  EXPECT_TRUE(sameList(store_->sessions(), {s1b, s3}));
}

TEST_P(StoreTest, AppendUpdateRefusesDuplicates) {
  StoredUpdate u = update("s", 1, {{"v", "first"}});
  EXPECT_TRUE(store_->appendUpdate(u));
  StoredUpdate again = update("s", 1, {{"v", "second"}});
  EXPECT_FALSE(store_->appendUpdate(again));
  EXPECT_FALSE(store_->appendUpdate(u));
  // The original is kept, once.
  EXPECT_TRUE(sameList(store_->updates("s", 0), {u}));
  // The same seq in another session is another update.
  StoredUpdate other = update("t", 1);
  EXPECT_TRUE(store_->appendUpdate(other));
  EXPECT_TRUE(sameList(store_->updates("t", 0), {other}));
  EXPECT_TRUE(sameList(store_->updates("s", 0), {u}));
}

TEST_P(StoreTest, GroupCommitReportsEachUpdate) {
  ASSERT_TRUE(store_->appendUpdate(update("s", 2)));
  std::vector<StoredUpdate> group = {update("s", 1, {{"v", "a"}}), update("s", 1, {{"v", "b"}}),
                                     update("s", 2), update("s", 3), update("t", 1)};
  EXPECT_EQ(store_->appendUpdates(group), (std::vector<bool>{true, false, false, true, true}));
  EXPECT_TRUE(sameList(store_->updates("s", 0), {group[0], update("s", 2), group[3]}));
  EXPECT_TRUE(sameList(store_->updates("t", 0), {group[4]}));
  EXPECT_TRUE(store_->appendUpdates({}).empty());
}

TEST_P(StoreTest, UpdatesAfterSeqInSeqOrder) {
  for (int64_t seq : {3, 1, 2, 10, 5}) ASSERT_TRUE(store_->appendUpdate(update("s", seq)));
  EXPECT_EQ(seqs(store_->updates("s", 0)), (std::vector<int64_t>{1, 2, 3, 5, 10}));
  EXPECT_EQ(seqs(store_->updates("s", 2)), (std::vector<int64_t>{3, 5, 10}));
  EXPECT_EQ(seqs(store_->updates("s", 4)), (std::vector<int64_t>{5, 10}));
  EXPECT_TRUE(store_->updates("s", 10).empty());
  EXPECT_TRUE(store_->updates("s", 1000).empty());
  EXPECT_EQ(seqs(store_->updates("s", -5)), (std::vector<int64_t>{1, 2, 3, 5, 10}));
  auto all = store_->updates("s", 0);
  ASSERT_EQ(all.size(), 5u);
  EXPECT_TRUE(same(all[2], update("s", 3)));
  EXPECT_TRUE(store_->updates("none", 0).empty());
}

TEST_P(StoreTest, ManyUpdatesKeepOrder) {
  for (int64_t seq = 1; seq <= 2000; ++seq) ASSERT_TRUE(store_->appendUpdate(update("s", seq)));
  auto all = store_->updates("s", 0);
  ASSERT_EQ(all.size(), 2000u);
  for (size_t i = 0; i < all.size(); ++i) ASSERT_EQ(all[i].seq, static_cast<int64_t>(i + 1));
  EXPECT_EQ(store_->updates("s", 1990).size(), 10u);
}

TEST_P(StoreTest, LastSeq) {
  EXPECT_EQ(store_->lastSeq("s"), 0);
  ASSERT_TRUE(store_->appendUpdate(update("s", 4)));
  EXPECT_EQ(store_->lastSeq("s"), 4);
  ASSERT_TRUE(store_->appendUpdate(update("s", 2)));
  EXPECT_EQ(store_->lastSeq("s"), 4);
  ASSERT_TRUE(store_->appendUpdate(update("s", 9)));
  EXPECT_EQ(store_->lastSeq("s"), 9);
  EXPECT_FALSE(store_->appendUpdate(update("s", 9)));
  EXPECT_EQ(store_->lastSeq("s"), 9);
  EXPECT_EQ(store_->lastSeq("t"), 0);
  int64_t big = std::numeric_limits<int64_t>::max();
  ASSERT_TRUE(store_->appendUpdate(update("t", big)));
  EXPECT_EQ(store_->lastSeq("t"), big);
}

TEST_P(StoreTest, IdCeilingOnlyGoesUp) {
  EXPECT_EQ(store_->idCeiling(), 0u);
  store_->raiseIdCeiling(64);
  EXPECT_EQ(store_->idCeiling(), 64u);
  store_->raiseIdCeiling(10);  // lower: ignored
  EXPECT_EQ(store_->idCeiling(), 64u);
  store_->raiseIdCeiling(128);
  EXPECT_EQ(store_->idCeiling(), 128u);
}

TEST_P(StoreTest, DeleteSessionCascades) {
  store_->putSession({"s1", "d", {{"n", 1}}, 1});
  store_->putSession({"s2", "d", {{"n", 2}}, 2});
  for (int64_t seq = 1; seq <= 5; ++seq) {
    ASSERT_TRUE(store_->appendUpdate(update("s1", seq)));
    ASSERT_TRUE(store_->appendUpdate(update("s2", seq)));
  }
  StoredPlan p1{"p1", "s1", {{"status", "done"}}, 1};
  StoredPlan p2{"p2", "s2", {{"status", "done"}}, 2};
  StoredPlan p3{"p3", "s1", {{"status", "running"}}, 3};
  StoredPlan stateless{"p4", "", {{"status", "done"}}, 4};
  for (const auto& p : {p1, p2, p3, stateless}) store_->putPlan(p);

  EXPECT_TRUE(store_->deleteSession("s1"));
  EXPECT_TRUE(store_->updates("s1", 0).empty());
  EXPECT_EQ(store_->lastSeq("s1"), 0);
  EXPECT_TRUE(store_->plans("s1").empty());
  EXPECT_FALSE(store_->plan("p1").has_value());
  EXPECT_FALSE(store_->plan("p3").has_value());
  // Nothing else is touched.
  ASSERT_EQ(store_->sessions().size(), 1u);
  EXPECT_EQ(store_->sessions()[0].id, "s2");
  EXPECT_EQ(store_->updates("s2", 0).size(), 5u);
  EXPECT_TRUE(sameList(store_->plans("s2"), {p2}));
  EXPECT_TRUE(sameList(store_->plans(""), {stateless}));

  // A session of the same id starts a fresh journal.
  EXPECT_FALSE(store_->deleteSession("s1"));
  store_->putSession({"s1", "d", {{"n", 3}}, 3});
  EXPECT_TRUE(store_->appendUpdate(update("s1", 1)));
  EXPECT_EQ(store_->lastSeq("s1"), 1);
  // Orphan updates (no session record) are removed too, though the call reports no session.
  ASSERT_TRUE(store_->appendUpdate(update("ghost", 1)));
  EXPECT_FALSE(store_->deleteSession("ghost"));
  EXPECT_TRUE(store_->updates("ghost", 0).empty());
}

TEST_P(StoreTest, UpdatesPageReadsTheJournalInPieces) {
  for (int64_t seq = 1; seq <= 25; ++seq) ASSERT_TRUE(store_->appendUpdate(update("s", seq)));
  ASSERT_TRUE(store_->appendUpdate(update("other", 3)));
  std::vector<int64_t> read;
  int64_t after = 0;
  size_t pages = 0;
  for (;;) {
    auto page = store_->updatesPage("s", after, 10);
    if (page.empty()) break;
    EXPECT_LE(page.size(), 10u);
    ++pages;
    for (const auto& u : page) {
      EXPECT_TRUE(same(u, update("s", u.seq)));
      read.push_back(u.seq);
    }
    after = page.back().seq;
  }
  EXPECT_EQ(pages, 3u);
  std::vector<int64_t> expected(25);
  std::iota(expected.begin(), expected.end(), 1);
  EXPECT_EQ(read, expected);
  EXPECT_EQ(seqs(store_->updatesPage("s", 20, 100)), (std::vector<int64_t>{21, 22, 23, 24, 25}));
  EXPECT_TRUE(store_->updatesPage("nobody", 0, 10).empty());
}

TEST_P(StoreTest, SnapshotsReplaceAndKeepBinaryGeometry) {
  EXPECT_FALSE(store_->snapshot("s").has_value());
  std::string geometry = "oct\0tree\xff\x01"s;  // bytes, not text
  store_->putSnapshot({"s", 10, {{"world", {{"n", 10}}}}, geometry, 100});
  store_->putSnapshot({"t", 3, {{"world", {{"n", 3}}}}, "", 101});
  auto a = store_->snapshot("s");
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->sessionId, "s");
  EXPECT_EQ(a->seq, 10);
  EXPECT_EQ(a->state, json({{"world", {{"n", 10}}}}));
  EXPECT_EQ(a->geometry, geometry);
  EXPECT_EQ(a->createdMs, 100);
  // One snapshot per session: the newer replaces it.
  store_->putSnapshot({"s", 20, {{"world", {{"n", 20}}}}, "", 200});
  a = store_->snapshot("s");
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->seq, 20);
  EXPECT_EQ(a->state["world"]["n"], 20);
  EXPECT_TRUE(a->geometry.empty());
  EXPECT_EQ(store_->snapshot("t")->seq, 3);
  EXPECT_THROW(store_->putSnapshot({"s", 21, json::value_t::discarded, "", 1}), StoreError);
  EXPECT_EQ(store_->snapshot("s")->seq, 20);
}

TEST_P(StoreTest, DeleteUpdatesRemovesTheOldestInRounds) {
  for (int64_t seq = 1; seq <= 30; ++seq) ASSERT_TRUE(store_->appendUpdate(update("s", seq)));
  for (int64_t seq = 1; seq <= 5; ++seq) ASSERT_TRUE(store_->appendUpdate(update("t", seq)));
  EXPECT_EQ(store_->deleteUpdates("s", 20, 8), 8u);  // 1..8
  EXPECT_EQ(seqs(store_->updates("s", 0)).front(), 9);
  EXPECT_EQ(store_->deleteUpdates("s", 20, 8), 8u);  // 9..16
  EXPECT_EQ(store_->deleteUpdates("s", 20, 8), 4u);  // 17..20: done
  EXPECT_EQ(store_->deleteUpdates("s", 20, 8), 0u);
  std::vector<int64_t> rest(10);
  std::iota(rest.begin(), rest.end(), 21);
  EXPECT_EQ(seqs(store_->updates("s", 0)), rest);
  EXPECT_EQ(store_->lastSeq("s"), 30);
  EXPECT_EQ(store_->updates("t", 0).size(), 5u);  // other sessions untouched
  EXPECT_EQ(store_->deleteUpdates("nobody", 100, 10), 0u);
}

TEST_P(StoreTest, DeletePlansAndSessionCascadeToSnapshot) {
  store_->putSession({"s", "d", {{"n", 1}}, 1});
  for (const char* id : {"p1", "p2", "p3"}) store_->putPlan({id, "s", {{"status", "done"}}, 1});
  EXPECT_EQ(store_->deletePlans({"p1", "p3", "missing"}), 2u);
  ASSERT_EQ(store_->plans("s").size(), 1u);
  EXPECT_EQ(store_->plans("s")[0].id, "p2");
  EXPECT_EQ(store_->deletePlans({}), 0u);
  store_->putSnapshot({"s", 4, {{"k", 1}}, "g", 5});
  EXPECT_TRUE(store_->deleteSession("s"));
  EXPECT_FALSE(store_->snapshot("s").has_value());
  EXPECT_TRUE(store_->plans("s").empty());
}

TEST_P(StoreTest, PlansPutGetList) {
  EXPECT_FALSE(store_->plan("p1").has_value());
  StoredPlan p1{"p1", "s", {{"status", "queued"}}, 10};
  StoredPlan p2{"p2", "s", {{"status", "queued"}}, 11};
  StoredPlan p3{"p3", "", {{"status", "done"}, {"result", {{"cost", 3.5}}}}, 12};
  StoredPlan p4{"p4", "t", {{"status", "failed"}}, 13};
  for (const auto& p : {p1, p2, p3, p4}) store_->putPlan(p);

  auto got = store_->plan("p1");
  ASSERT_TRUE(got.has_value());
  EXPECT_TRUE(same(*got, p1));
  EXPECT_TRUE(sameList(store_->plans("s"), {p1, p2}));
  EXPECT_TRUE(sameList(store_->plans(""), {p3}));
  EXPECT_TRUE(sameList(store_->plans("t"), {p4}));
  EXPECT_TRUE(store_->plans("u").empty());

  // Updating a plan's record (queued -> done) keeps its place in the listing.
  StoredPlan p1done{"p1", "s", {{"status", "done"}, {"result", {{"steps", json::array()}}}}, 20};
  store_->putPlan(p1done);
  EXPECT_TRUE(sameList(store_->plans("s"), {p1done, p2}));
  got = store_->plan("p1");
  ASSERT_TRUE(got.has_value());
  EXPECT_TRUE(same(*got, p1done));
}

TEST_P(StoreTest, JsonRoundTripUnicodeAndLargeBodies) {
  json body = {
      {"ascii", "plain"},
      {"latin", "caf\xc3\xa9 na\xc3\xafve"},
      {"cjk", "\xe8\xa8\x88\xe7\x94\xbb"},
      {"emoji", "\xf0\x9f\xa4\x96\xf0\x9f\x91\x8b"},
      {"escapes", "quote\" backslash\\ tab\t newline\n nul\0 end"s},
      {"\xc3\xa9t\xc3\xa9", "unicode key"},
      {"ints", {0, -1, std::numeric_limits<int64_t>::min(), std::numeric_limits<int64_t>::max()}},
      {"unsigned", std::numeric_limits<uint64_t>::max()},
      {"doubles", {0.1, -2.5e-300, 1e300, 3.141592653589793}},
      {"nested", {{"a", {{"b", {{"c", json::array({true, false, nullptr})}}}}}}},
      {"empty", {{"obj", json::object()}, {"arr", json::array()}, {"str", ""}}},
  };
  // About 4 MiB of text spread over many elements plus one long string.
  json big = json::array();
  for (int i = 0; i < 20000; ++i)
    big.push_back({{"i", i}, {"pad", std::string(100, 'a' + i % 26)}});
  body["big"] = big;
  body["long"] = std::string(2 << 20, 'z');

  ASSERT_TRUE(store_->appendUpdate({"s", 1, body, 7}));
  store_->putSession({"s", "d", body, 8});
  store_->putPlan({"p", "s", body, 9});

  auto us = store_->updates("s", 0);
  ASSERT_EQ(us.size(), 1u);
  EXPECT_TRUE(us[0].body == body);
  EXPECT_EQ(us[0].body.dump(), body.dump());
  EXPECT_EQ(us[0].body["emoji"].get<std::string>(), "\xf0\x9f\xa4\x96\xf0\x9f\x91\x8b");
  EXPECT_EQ(us[0].body["unsigned"].get<uint64_t>(), std::numeric_limits<uint64_t>::max());
  EXPECT_EQ(us[0].body["doubles"][0].get<double>(), 0.1);
  ASSERT_EQ(store_->sessions().size(), 1u);
  EXPECT_TRUE(store_->sessions()[0].spec == body);
  auto p = store_->plan("p");
  ASSERT_TRUE(p.has_value());
  EXPECT_TRUE(p->record == body);
  // Scalars and arrays are bodies too.
  ASSERT_TRUE(store_->appendUpdate({"s", 2, "just a string", 0}));
  ASSERT_TRUE(store_->appendUpdate({"s", 3, json::array({1, 2}), 0}));
  ASSERT_TRUE(store_->appendUpdate({"s", 4, nullptr, 0}));
  us = store_->updates("s", 1);
  ASSERT_EQ(us.size(), 3u);
  EXPECT_EQ(us[0].body, json("just a string"));
  EXPECT_EQ(us[1].body, json::array({1, 2}));
  EXPECT_TRUE(us[2].body.is_null());
}

TEST_P(StoreTest, NonFiniteNumbersBecomeNull) {
  // JSON text has no NaN or infinity: both stores store them as null.
  json body = {{"nan", std::nan("")}, {"inf", std::numeric_limits<double>::infinity()}};
  ASSERT_TRUE(store_->appendUpdate({"s", 1, body, 0}));
  auto us = store_->updates("s", 0);
  ASSERT_EQ(us.size(), 1u);
  EXPECT_TRUE(us[0].body["nan"].is_null());
  EXPECT_TRUE(us[0].body["inf"].is_null());
}

TEST_P(StoreTest, InvalidUtf8IsRefusedWithStoreError) {
  json bad = {{"text", "\xff\xfe broken"}};
  EXPECT_THROW(store_->appendUpdate({"s", 1, bad, 0}), StoreError);
  EXPECT_THROW(store_->putSession({"s", "d", bad, 0}), StoreError);
  EXPECT_THROW(store_->putPlan({"p", "s", bad, 0}), StoreError);
  EXPECT_THROW(store_->appendUpdate({"s", 2, json(json::value_t::discarded), 0}), StoreError);
  try {
    store_->appendUpdate({"s", 1, bad, 0});
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("appendUpdate"), std::string::npos) << e.what();
  }
  // Nothing was stored, and the store still works.
  EXPECT_TRUE(store_->updates("s", 0).empty());
  EXPECT_TRUE(store_->sessions().empty());
  EXPECT_FALSE(store_->plan("p").has_value());
  EXPECT_TRUE(store_->appendUpdate(update("s", 1)));
}

TEST_P(StoreTest, ConcurrentAppendsToDifferentSessions) {
  constexpr int kThreads = 4;
  constexpr int64_t kPerThread = 500;
  std::atomic<int> refused{0};
  std::atomic<bool> stop{false};
  std::vector<std::thread> writers;
  for (int t = 0; t < kThreads; ++t) {
    writers.emplace_back([&, t] {
      std::string session = "s" + std::to_string(t);
      try {
        store_->putSession({session, "d", {{"thread", t}}, t});
        for (int64_t seq = 1; seq <= kPerThread; ++seq) {
          if (!store_->appendUpdate(update(session, seq, {{"t", t}, {"seq", seq}}))) ++refused;
          if (seq % 100 == 0)
            store_->putPlan({session + "-p" + std::to_string(seq), session, {{"seq", seq}}, seq});
        }
      } catch (const std::exception&) {
        ++refused;
      }
    });
  }
  // A reader running alongside sees each journal as a gapless prefix.
  std::atomic<int> badReads{0};
  std::thread reader([&] {
    while (!stop) {
      for (int t = 0; t < kThreads; ++t) {
        std::string session = "s" + std::to_string(t);
        int64_t last = store_->lastSeq(session);
        auto us = store_->updates(session, 0);
        if (static_cast<int64_t>(us.size()) < last) ++badReads;
        for (size_t i = 0; i < us.size(); ++i)
          if (us[i].seq != static_cast<int64_t>(i + 1)) ++badReads;
      }
    }
  });
  for (auto& w : writers) w.join();
  stop = true;
  reader.join();
  EXPECT_EQ(refused, 0);
  EXPECT_EQ(badReads, 0);
  EXPECT_EQ(store_->sessions().size(), static_cast<size_t>(kThreads));
  for (int t = 0; t < kThreads; ++t) {
    std::string session = "s" + std::to_string(t);
    auto us = store_->updates(session, 0);
    ASSERT_EQ(us.size(), static_cast<size_t>(kPerThread));
    for (int64_t i = 0; i < kPerThread; ++i) {
      ASSERT_EQ(us[i].seq, i + 1);
      ASSERT_EQ(us[i].body["t"], t);
    }
    EXPECT_EQ(store_->lastSeq(session), kPerThread);
    EXPECT_EQ(store_->plans(session).size(), 5u);
  }
}

TEST_P(StoreTest, ConcurrentDuplicateAppendsStoreEachSeqOnce) {
  constexpr int kThreads = 4;
  constexpr int64_t kSeqs = 300;
  std::atomic<int> accepted{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t)
    threads.emplace_back([&, t] {
      for (int64_t seq = 1; seq <= kSeqs; ++seq)
        if (store_->appendUpdate(update("s", seq, {{"by", t}}))) ++accepted;
    });
  for (auto& th : threads) th.join();
  EXPECT_EQ(accepted, kSeqs);
  auto us = store_->updates("s", 0);
  ASSERT_EQ(us.size(), static_cast<size_t>(kSeqs));
  for (int64_t i = 0; i < kSeqs; ++i) EXPECT_EQ(us[i].seq, i + 1);
}

// ---------------------------------------------------------------------------------------------
// SQLite only.

class SqliteStoreTest : public ::testing::Test {
 protected:
  std::string dbPath() const { return dir_.path() + "/hatp.db"; }
  // Runs SQL on the file with a separate raw connection.
  void rawExec(const std::string& sql) {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(dbPath().c_str(), &db), SQLITE_OK);
    char* err = nullptr;
    int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err);
    std::string msg = err ? err : "";
    sqlite3_free(err);
    sqlite3_close(db);
    ASSERT_EQ(rc, SQLITE_OK) << msg;
  }
  std::string rawQuery(const std::string& sql) {
    sqlite3* db = nullptr;
    std::string out;
    if (sqlite3_open(dbPath().c_str(), &db) == SQLITE_OK) {
      sqlite3_stmt* st = nullptr;
      if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK &&
          sqlite3_step(st) == SQLITE_ROW) {
        auto* p = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
        out = p ? p : "";
      }
      sqlite3_finalize(st);
    }
    sqlite3_close(db);
    return out;
  }
  TempDir dir_;
};

TEST_F(SqliteStoreTest, DataSurvivesCloseAndReopen) {
  StoredDomain d1{"d1", "One", "(domain one)", 1};
  StoredDomain d2{"d2", "Two", "(domain two \xe2\x9c\x93)", 2};
  StoredSession s1{"s1", "d1", {{"state", "(at r l)"}, {"agents", {"r"}}}, 3};
  StoredSession s2{"s2", "d2", {{"state", ""}}, 4};
  StoredPlan p1{"p1", "s1", {{"status", "done"}, {"cost", 2}}, 5};
  StoredPlan p2{"p2", "", {{"status", "failed"}}, 6};
  {
    auto store = openSqliteStore(dbPath());
    store->putDomain(d2);
    store->putDomain(d1);
    store->putSession(s1);
    store->putSession(s2);
    for (int64_t seq = 1; seq <= 50; ++seq) ASSERT_TRUE(store->appendUpdate(update("s1", seq)));
    ASSERT_TRUE(store->appendUpdate(update("s2", 7)));
    store->putPlan(p1);
    store->putPlan(p2);
  }
  {
    auto store = openSqliteStore(dbPath());
    EXPECT_TRUE(sameList(store->domains(), {d2, d1}));
    EXPECT_TRUE(sameList(store->sessions(), {s1, s2}));
    EXPECT_EQ(store->lastSeq("s1"), 50);
    EXPECT_EQ(store->updates("s1", 0).size(), 50u);
    EXPECT_TRUE(same(store->updates("s1", 49).at(0), update("s1", 50)));
    EXPECT_TRUE(sameList(store->updates("s2", 0), {update("s2", 7)}));
    EXPECT_FALSE(store->appendUpdate(update("s1", 50)));  // duplicates still refused
    EXPECT_TRUE(sameList(store->plans("s1"), {p1}));
    EXPECT_TRUE(sameList(store->plans(""), {p2}));
    // Changes after the reopen are kept in order too.
    StoredDomain d3{"d3", "Three", "", 7};
    store->putDomain(d3);
    EXPECT_TRUE(store->deleteSession("s1"));
    EXPECT_TRUE(sameList(store->domains(), {d2, d1, d3}));
  }
  {
    auto store = openSqliteStore(dbPath());
    EXPECT_EQ(store->domains().size(), 3u);
    EXPECT_TRUE(sameList(store->sessions(), {s2}));
    EXPECT_TRUE(store->updates("s1", 0).empty());
    EXPECT_FALSE(store->plan("p1").has_value());
  }
}

TEST_F(SqliteStoreTest, UsesWalModeAndSchemaVersion) {
  openSqliteStore(dbPath());
  EXPECT_EQ(rawQuery("PRAGMA journal_mode"), "wal");  // WAL mode is persistent
  EXPECT_EQ(rawQuery("PRAGMA user_version"), "3");
  EXPECT_EQ(rawQuery("PRAGMA application_id"), std::to_string(0x48415450));
}

TEST_F(SqliteStoreTest, TwoStoresOnOneFileSeeEachOther) {
  auto a = openSqliteStore(dbPath());
  auto b = openSqliteStore(dbPath());
  ASSERT_TRUE(a->appendUpdate(update("s", 1)));
  EXPECT_FALSE(b->appendUpdate(update("s", 1)));
  ASSERT_TRUE(b->appendUpdate(update("s", 2)));
  EXPECT_EQ(a->lastSeq("s"), 2);
}

TEST_F(SqliteStoreTest, MissingDirectoryThrowsAndCreatesNothing) {
  std::string missing = dir_.path() + "/no/such/dir";
  try {
    openSqliteStore(missing + "/hatp.db");
    FAIL() << "expected StoreError";
  } catch (const StoreError& e) {
    std::string what = e.what();
    EXPECT_NE(what.find("does not exist"), std::string::npos) << what;
    EXPECT_NE(what.find(dir_.path() + "/no/such/dir"), std::string::npos) << what;
  }
  EXPECT_FALSE(std::filesystem::exists(dir_.path() + "/no"));
  EXPECT_TRUE(std::filesystem::is_empty(dir_.path()));
  EXPECT_THROW(openSqliteStore(""), StoreError);
}

TEST_F(SqliteStoreTest, PathThatIsADirectoryThrows) {
  std::filesystem::create_directory(dbPath());
  EXPECT_THROW(openSqliteStore(dbPath()), StoreError);
}

TEST_F(SqliteStoreTest, FileThatIsNotADatabaseThrows) {
  {
    std::ofstream f(dbPath());
    f << "this is not an SQLite database, it is a text file long enough to have a header\n";
    f << std::string(200, '#');
  }
  try {
    openSqliteStore(dbPath());
    FAIL() << "expected StoreError";
  } catch (const StoreError& e) {
    std::string what = e.what();
    EXPECT_NE(what.find("openSqliteStore"), std::string::npos) << what;
    EXPECT_NE(what.find("not a database"), std::string::npos) << what;
  }
}

TEST_F(SqliteStoreTest, ForeignDatabaseIsRefused) {
  rawExec("CREATE TABLE customers(id INTEGER PRIMARY KEY, name TEXT)");
  try {
    openSqliteStore(dbPath());
    FAIL() << "expected StoreError";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("not a hatp store"), std::string::npos) << e.what();
  }
  EXPECT_EQ(rawQuery("SELECT count(*) FROM sqlite_schema"), "1");  // left as it was
}

TEST_F(SqliteStoreTest, NewerSchemaVersionIsRefused) {
  { openSqliteStore(dbPath())->putDomain({"d", "n", "s", 1}); }
  rawExec("PRAGMA user_version=4");
  try {
    openSqliteStore(dbPath());
    FAIL() << "expected StoreError";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("schema version 4"), std::string::npos) << e.what();
  }
  rawExec("PRAGMA user_version=3");
  EXPECT_EQ(openSqliteStore(dbPath())->domains().size(), 1u);
}

// A data directory written before the id ceiling existed (schema 1) is migrated on open.
TEST_F(SqliteStoreTest, SchemaOneIsMigrated) {
  { openSqliteStore(dbPath())->putDomain({"d7", "n", "s", 1}); }
  rawExec("DROP TABLE meta");
  rawExec("DROP TABLE snapshots");
  rawExec("PRAGMA user_version=1");
  auto store = openSqliteStore(dbPath());
  EXPECT_EQ(rawQuery("PRAGMA user_version"), "3");
  EXPECT_EQ(store->domains().size(), 1u);
  EXPECT_EQ(store->idCeiling(), 0u);
  store->raiseIdCeiling(64);
  EXPECT_EQ(openSqliteStore(dbPath())->idCeiling(), 64u);
}

// A data directory of schema 2 (before snapshots) is migrated on open.
TEST_F(SqliteStoreTest, SchemaTwoIsMigratedAndSnapshotsSurviveReopen) {
  { openSqliteStore(dbPath())->appendUpdate(update("s", 1)); }
  rawExec("DROP TABLE snapshots");
  rawExec("PRAGMA user_version=2");
  {
    auto store = openSqliteStore(dbPath());
    EXPECT_EQ(rawQuery("PRAGMA user_version"), "3");
    EXPECT_FALSE(store->snapshot("s").has_value());
    store->putSnapshot({"s", 1, {{"n", 1}}, "\x00\x01"s, 7});
  }
  auto store = openSqliteStore(dbPath());
  auto snap = store->snapshot("s");
  ASSERT_TRUE(snap.has_value());
  EXPECT_EQ(snap->seq, 1);
  EXPECT_EQ(snap->geometry, "\x00\x01"s);
  EXPECT_EQ(store->updates("s", 0).size(), 1u);
}

TEST_F(SqliteStoreTest, ErrorsNameTheOperationAndTheSqliteMessage) {
  auto store = openSqliteStore(dbPath());
  rawExec("DROP TABLE plans");  // sabotage: the cached statement now fails
  try {
    store->putPlan({"p", "s", {{"a", 1}}, 0});
    FAIL() << "expected StoreError";
  } catch (const StoreError& e) {
    std::string what = e.what();
    EXPECT_NE(what.find("putPlan"), std::string::npos) << what;
    EXPECT_NE(what.find("no such table"), std::string::npos) << what;
  }
  // Other tables still work.
  EXPECT_TRUE(store->appendUpdate(update("s", 1)));
  // A failure inside deleteSession rolls it back: the updates stay.
  EXPECT_THROW(store->deleteSession("s"), StoreError);
  EXPECT_EQ(store->lastSeq("s"), 1);
}

// ---------------------------------------------------------------------------------------------
// Checkpoints: the writer's commits do not checkpoint (a thread does), the WAL stays bounded and
// is emptied at close.

uintmax_t fileSize(const std::string& path) {
  std::error_code ec;
  uintmax_t n = std::filesystem::file_size(path, ec);
  return ec ? 0 : n;
}

json paddedBody(int64_t seq, size_t bytes) {
  return {{"seq", seq}, {"pad", std::string(bytes, static_cast<char>('a' + seq % 26))}};
}

// Below SQLite's automatic threshold (1000 pages) nothing would copy the WAL into the database
// file; the background checkpointer does, within about half a second of the last commit.
TEST_F(SqliteStoreTest, BackgroundCheckpointCopiesTheWalAfterCommits) {
  auto store = openSqliteStore(dbPath());
  const uintmax_t before = fileSize(dbPath());
  for (int64_t seq = 1; seq <= 150; ++seq)  // about 450 WAL frames
    ASSERT_TRUE(store->appendUpdate({"s", seq, paddedBody(seq, 4000), seq}));
  ASSERT_GT(fileSize(dbPath() + "-wal"), 500'000u);
  auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (fileSize(dbPath()) < before + 500'000 && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_GE(fileSize(dbPath()), before + 500'000)
      << "the updates were not checkpointed into the database file";
  EXPECT_EQ(store->updates("s", 0).size(), 150u);
}

// 48 MB of updates as fast as one thread writes them: without checkpoints the WAL would hold
// all of it; the store keeps it under 8000 pages of 4 KiB (about 33 MB) however far the
// checkpointer falls behind, usually far less. Everything is there after reopening.
TEST_F(SqliteStoreTest, WalStaysBoundedUnderHeavyWritesAndDataSurvivesReopen) {
  constexpr int64_t kUpdates = 4000;
  constexpr size_t kBytes = 12000;
  {
    auto store = openSqliteStore(dbPath());
    uintmax_t maxWal = 0;
    for (int64_t seq = 1; seq <= kUpdates; ++seq) {
      ASSERT_TRUE(store->appendUpdate({"s", seq, paddedBody(seq, kBytes), seq}));
      if (seq % 100 == 0) maxWal = std::max(maxWal, fileSize(dbPath() + "-wal"));
    }
    maxWal = std::max(maxWal, fileSize(dbPath() + "-wal"));
    EXPECT_LE(maxWal, 8064u * (4096 + 24) + 32) << "WAL of " << maxWal << " bytes";
    EXPECT_EQ(store->lastSeq("s"), kUpdates);
  }
  auto store = openSqliteStore(dbPath());
  auto us = store->updates("s", 0);
  ASSERT_EQ(us.size(), static_cast<size_t>(kUpdates));
  for (int64_t i = 0; i < kUpdates; ++i) {
    ASSERT_EQ(us[i].seq, i + 1);
    ASSERT_TRUE(us[i].body == paddedBody(i + 1, kBytes)) << "seq " << i + 1;
  }
}

// Closing checkpoints everything and empties the WAL even while another connection keeps the
// file open (then SQLite itself would leave the WAL as it is).
TEST_F(SqliteStoreTest, CloseEmptiesTheWal) {
  auto store = openSqliteStore(dbPath());
  auto other = openSqliteStore(dbPath());  // the schema is there: it writes nothing
  for (int64_t seq = 1; seq <= 200; ++seq)
    ASSERT_TRUE(store->appendUpdate({"s", seq, paddedBody(seq, 4000), seq}));
  ASSERT_GT(fileSize(dbPath() + "-wal"), 0u);
  store.reset();
  EXPECT_EQ(fileSize(dbPath() + "-wal"), 0u);
  EXPECT_EQ(other->lastSeq("s"), 200);
}

TEST_F(SqliteStoreTest, UnknownOptionValuesAreRefused) {
  SqliteOptions checkpoint;
  checkpoint.checkpoint = "sometimes";
  SqliteOptions sync;
  sync.synchronous = "OFF";
  for (const auto& [options, word] :
       {std::pair(checkpoint, "sometimes"), std::pair(sync, "'OFF'")}) {
    try {
      openSqliteStore(dbPath(), options);
      ADD_FAILURE() << "no error for " << word;
    } catch (const StoreError& e) {
      EXPECT_NE(std::string(e.what()).find(word), std::string::npos) << e.what();
    }
  }
  EXPECT_FALSE(std::filesystem::exists(dbPath()));
}

// The options replace the environment variables of earlier versions: the library reads none.
TEST_F(SqliteStoreTest, OptionsSetSynchronousModeAndTrace) {
  SqliteOptions options;
  options.synchronous = "full";
  options.traceFile = dir_.path() + "/trace.txt";
  setenv("HATP_SQLITE_SYNC", "EXTRA", 1);  // ignored
  {
    auto store = openSqliteStore(dbPath(), options);
    ASSERT_TRUE(store->appendUpdate(update("s", 1)));
  }
  unsetenv("HATP_SQLITE_SYNC");
  std::ifstream in(options.traceFile);
  std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(all.find("write appendUpdate"), std::string::npos) << all;
}

// ---------------------------------------------------------------------------------------------
// Crash safety: a child appends and acknowledges each update on a pipe; the parent kills it with
// SIGKILL at a random moment (during a commit, a background checkpoint, or between them) and
// checks that every acknowledged update is there exactly once.

// 1 to 19 KB: a round writes 2 to 6 MB, so the kill lands among background checkpoints.
json crashBody(int64_t seq) {
  return paddedBody(seq, 1000 + static_cast<size_t>(seq % 7) * 3000);
}

using StoreOpener = std::function<std::unique_ptr<Store>()>;

// Appends updates after the last stored one and acknowledges each on `fd`. With
// `snapshotEvery`, every that many updates it also writes a snapshot (whose state is a function
// of its seq) and deletes the journal up to 10 behind it, in rounds of 7.
[[noreturn]] void crashChild(const StoreOpener& openStore, int fd, int64_t snapshotEvery) {
  int code = 0;
  try {
    auto store = openStore();
    auto snap = store->snapshot("s");
    int64_t seq = std::max(store->lastSeq("s"), snap ? snap->seq : 0);
    for (;;) {
      ++seq;
      if (!store->appendUpdate({"s", seq, crashBody(seq), seq})) {
        code = 4;
        break;
      }
      std::string line = std::to_string(seq) + "\n";
      if (write(fd, line.data(), line.size()) != static_cast<ssize_t>(line.size())) {
        code = 5;
        break;
      }
      if (snapshotEvery > 0 && seq % snapshotEvery == 0) {
        store->putSnapshot(
            {"s", seq, {{"sum", seq * (seq + 1) / 2}}, std::string(seq % 5000, 'g'), seq});
        while (store->deleteUpdates("s", seq - 10, 7) > 0) {
        }
      }
    }
  } catch (...) {
    code = 3;
  }
  _exit(code);
}

// Runs crashChild on the store `openStore` opens in a child process and kills it with SIGKILL
// `delayUs` after its `killAfter`th acknowledgement (landing at an arbitrary point of an append, a
// checkpoint or a snapshot); `acks` gets the seqs it acknowledged.
void crashRound(const StoreOpener& openStore, int64_t snapshotEvery, int killAfter, int delayUs,
                std::vector<int64_t>& acks) {
  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    close(fds[0]);
    crashChild(openStore, fds[1], snapshotEvery);
  }
  close(fds[1]);
  std::string pending;
  bool killed = false;
  char buf[4096];
  for (;;) {
    ssize_t n = read(fds[0], buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // EOF: the child is gone
    pending.append(buf, static_cast<size_t>(n));
    size_t nl;
    while ((nl = pending.find('\n')) != std::string::npos) {
      acks.push_back(std::stoll(pending.substr(0, nl)));
      pending.erase(0, nl + 1);
    }
    if (!killed && static_cast<int>(acks.size()) >= killAfter) {
      usleep(static_cast<useconds_t>(delayUs));
      kill(pid, SIGKILL);
      killed = true;
    }
  }
  close(fds[0]);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)
      << "child exited on its own, status " << status;
  EXPECT_TRUE(pending.empty()) << "partial ack line";
}

// Kills a child appending through `openStore` 4 times; checks the journal after each kill.
void checkAcknowledgedUpdatesSurviveKill9(const StoreOpener& openStore) {
  unsigned seed = std::random_device{}();
  SCOPED_TRACE("seed " + std::to_string(seed));
  std::mt19937 rng(seed);
  int64_t stored = 0;  // updates 1..stored are in the store after the previous round
  for (int round = 0; round < 4; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    const int killAfter = 200 + static_cast<int>(rng() % 400);
    const int delayUs = static_cast<int>(rng() % 3000);
    std::vector<int64_t> acks;
    ASSERT_NO_FATAL_FAILURE(crashRound(openStore, 0, killAfter, delayUs, acks));

    // The acks are the seqs after the previous round's, in order.
    ASSERT_GE(acks.size(), static_cast<size_t>(killAfter));
    for (size_t i = 0; i < acks.size(); ++i)
      ASSERT_EQ(acks[i], stored + 1 + static_cast<int64_t>(i));
    const int64_t lastAcked = acks.back();

    auto store = openStore();
    auto us = store->updates("s", 0);
    // Everything acknowledged, each once; at most the one in flight beyond it.
    ASSERT_GE(static_cast<int64_t>(us.size()), lastAcked);
    ASSERT_LE(static_cast<int64_t>(us.size()), lastAcked + 1);
    for (size_t i = 0; i < us.size(); ++i) {
      int64_t seq = static_cast<int64_t>(i + 1);
      ASSERT_EQ(us[i].seq, seq);
      ASSERT_EQ(us[i].receivedMs, seq);
      ASSERT_TRUE(us[i].body == crashBody(seq)) << "seq " << seq;
    }
    EXPECT_EQ(store->lastSeq("s"), static_cast<int64_t>(us.size()));
    stored = static_cast<int64_t>(us.size());
    // The store is healthy: it takes new updates and refuses old ones.
    EXPECT_FALSE(store->appendUpdate({"s", 1, crashBody(1), 1}));
  }
}

// The same with snapshots and pruning: every 40 updates the child writes a snapshot (whose state
// is a function of its seq) and deletes the journal up to 10 behind it, acknowledging only
// appends. After the kill, the snapshot plus the journal after it must hold every acknowledged
// update exactly once: the state a recovery would rebuild.
TEST_F(SqliteStoreTest, SnapshotAndJournalTailHoldEveryAcknowledgedUpdateAfterKill9) {
  unsigned seed = std::random_device{}();
  SCOPED_TRACE("seed " + std::to_string(seed));
  std::mt19937 rng(seed);
  int64_t known = 0;  // the last seq present after the previous round
  for (int round = 0; round < 4; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    const int killAfter = 150 + static_cast<int>(rng() % 300);
    const int delayUs = static_cast<int>(rng() % 3000);
    std::vector<int64_t> acks;
    ASSERT_NO_FATAL_FAILURE(
        crashRound([&] { return openSqliteStore(dbPath()); }, 40, killAfter, delayUs, acks));
    for (size_t i = 0; i < acks.size(); ++i)
      ASSERT_EQ(acks[i], known + 1 + static_cast<int64_t>(i));
    const int64_t lastAcked = acks.empty() ? known : acks.back();

    auto store = openSqliteStore(dbPath());
    auto snap = store->snapshot("s");
    ASSERT_TRUE(snap.has_value());
    const int64_t S = snap->seq;
    EXPECT_EQ(S % 40, 0);
    EXPECT_EQ(snap->state["sum"], S * (S + 1) / 2);
    EXPECT_EQ(snap->geometry, std::string(S % 5000, 'g'));
    ASSERT_LE(S, lastAcked + 1);
    // The journal after the snapshot: S+1, S+2, ... without a gap, up to the last acknowledged
    // (or the one in flight).
    int64_t expect = S;
    for (const auto& u : store->updates("s", S)) {
      ASSERT_EQ(u.seq, ++expect);
      ASSERT_TRUE(u.body == crashBody(u.seq)) << "seq " << u.seq;
    }
    ASSERT_GE(expect, lastAcked);
    ASSERT_LE(expect, lastAcked + 1);
    // The retention never went past the snapshot: at most 10 kept behind it, and they are whole.
    auto all = store->updates("s", 0);
    ASSERT_FALSE(all.empty());
    EXPECT_GE(all.front().seq, std::max<int64_t>(1, S - 50));  // the previous prune's bound
    EXPECT_LE(all.front().seq, S + 1);
    known = expect;
  }
}

TEST_F(SqliteStoreTest, AcknowledgedUpdatesSurviveKill9) {
  checkAcknowledgedUpdatesSurviveKill9([&] { return openSqliteStore(dbPath()); });
}

// ---------------------------------------------------------------------------------------------
// PostgreSQL only: a real server (pg_test_server.hpp), a schema of its own per test.

class PostgresStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    HATP_REQUIRE_PG();
    schema_ = std::make_unique<testing::PgSchema>();
  }
  std::unique_ptr<Store> open() { return openPostgresStore(schema_->url()); }
  std::string sql(const std::string& text) { return schema_->exec(text); }
  std::unique_ptr<testing::PgSchema> schema_;
};

TEST_F(PostgresStoreTest, DataSurvivesCloseAndReopen) {
  StoredDomain d1{"d1", "One", "(domain one)\0with nul"s, 1};
  StoredSession s1{"s1", "d1", {{"state", "(at r l)"}}, 3};
  StoredPlan p1{"p1", "s1", {{"status", "done"}, {"cost", 2}}, 5};
  {
    auto store = open();
    store->putDomain(d1);
    store->putSession(s1);
    for (int64_t seq = 1; seq <= 50; ++seq) ASSERT_TRUE(store->appendUpdate(update("s1", seq)));
    store->putPlan(p1);
    store->raiseIdCeiling(640);
  }
  auto store = open();
  EXPECT_TRUE(sameList(store->domains(), {d1}));
  EXPECT_TRUE(sameList(store->sessions(), {s1}));
  EXPECT_EQ(store->lastSeq("s1"), 50);
  EXPECT_FALSE(store->appendUpdate(update("s1", 50)));  // duplicates still refused
  EXPECT_TRUE(sameList(store->plans("s1"), {p1}));
  EXPECT_EQ(store->idCeiling(), 640u);
}

TEST_F(PostgresStoreTest, SchemaIsVersionedAndMigratedOnce) {
  auto a = open();
  auto b = open();  // a second node on the same schema: nothing more to migrate
  EXPECT_EQ(sql("SELECT count(*) FROM schema_version"), std::to_string(postgresSchemaVersion()));
  EXPECT_EQ(sql("SELECT max(version) FROM schema_version"),
            std::to_string(postgresSchemaVersion()));
  // The journal's uniqueness is PostgreSQL's, not only the store's: a raw duplicate fails.
  sql("INSERT INTO updates VALUES('s', 1, '{}', 0)");
  EXPECT_THROW(sql("INSERT INTO updates VALUES('s', 1, '{}', 0)"), std::runtime_error);
  EXPECT_FALSE(b->appendUpdate(update("s", 1)));
}

TEST_F(PostgresStoreTest, NodesStartingTogetherMigrateOnce) {
  std::vector<std::thread> threads;
  std::atomic<int> failed{0};
  for (int i = 0; i < 4; ++i)
    threads.emplace_back([&] {
      try {
        open()->putDomain({"d", "n", "s", 1});
      } catch (const std::exception& e) {
        ++failed;
        ADD_FAILURE() << e.what();
      }
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(failed, 0);
  EXPECT_EQ(sql("SELECT count(*) FROM schema_version"), std::to_string(postgresSchemaVersion()));
}

TEST_F(PostgresStoreTest, ForeignSchemaIsRefusedAndLeftAlone) {
  sql("CREATE TABLE customers(id integer PRIMARY KEY, name text)");
  try {
    open();
    FAIL() << "expected StoreError";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("not a hatp store"), std::string::npos) << e.what();
  }
  EXPECT_EQ(sql("SELECT count(*) FROM pg_tables WHERE schemaname = current_schema()"), "1");
}

TEST_F(PostgresStoreTest, NewerSchemaVersionIsRefused) {
  open()->putDomain({"d", "n", "s", 1});
  int newer = postgresSchemaVersion() + 1;
  sql("INSERT INTO schema_version(version, description) VALUES(" + std::to_string(newer) +
      ", 'from the future')");
  try {
    open();
    FAIL() << "expected StoreError";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("has version " + std::to_string(newer)), std::string::npos)
        << e.what();
  }
  sql("DELETE FROM schema_version WHERE version = " + std::to_string(newer));
  EXPECT_EQ(open()->domains().size(), 1u);
}

TEST_F(PostgresStoreTest, MissingSchemaAndBadServerAreClearErrors) {
  try {
    openPostgresStore(testing::pgServer().url + "?options=-csearch_path%3Dno_such_schema");
    FAIL() << "expected StoreError";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("search_path"), std::string::npos) << e.what();
  }
  // A port nobody listens on; the password is not repeated in the message.
  try {
    openPostgresStore("postgresql://hatp:secret@127.0.0.1:1/postgres?connect_timeout=2");
    FAIL() << "expected StoreError";
  } catch (const StoreError& e) {
    std::string what = e.what();
    EXPECT_NE(what.find("cannot connect"), std::string::npos) << what;
    EXPECT_EQ(what.find("secret"), std::string::npos) << what;
    EXPECT_NE(what.find("hatp:***@127.0.0.1:1"), std::string::npos) << what;
  }
}

TEST_F(PostgresStoreTest, ErrorsNameTheOperationAndGroupsAreAllOrNone) {
  auto store = open();
  sql("DROP TABLE plans");
  try {
    store->putPlan({"p", "s", {{"a", 1}}, 0});
    FAIL() << "expected StoreError";
  } catch (const StoreError& e) {
    std::string what = e.what();
    EXPECT_NE(what.find("putPlan"), std::string::npos) << what;
    EXPECT_NE(what.find("plans"), std::string::npos) << what;
  }
  EXPECT_TRUE(store->appendUpdate(update("s", 1)));
  // deleteSession fails on the missing table: the updates stay (one transaction).
  EXPECT_THROW(store->deleteSession("s"), StoreError);
  EXPECT_EQ(store->lastSeq("s"), 1);
  // A group whose last update cannot be stored stores none of them.
  sql("ALTER TABLE updates ADD CONSTRAINT small_seq CHECK (seq < 100)");
  std::vector<StoredUpdate> group = {update("s", 2), update("s", 3), update("s", 100)};
  EXPECT_THROW(store->appendUpdates(group), StoreError);
  EXPECT_EQ(store->lastSeq("s"), 1);
  group.pop_back();
  EXPECT_EQ(store->appendUpdates(group), (std::vector<bool>{true, true}));
  EXPECT_EQ(store->appendUpdates(group), (std::vector<bool>{false, false}));
  EXPECT_EQ(store->lastSeq("s"), 3);
}

// The server ends the store's connections (as a restart of PostgreSQL or a network cut would):
// the call that finds its connection broken fails, later calls reconnect.
TEST_F(PostgresStoreTest, BrokenConnectionsAreReconnected) {
  auto store = open();
  ASSERT_TRUE(store->appendUpdate(update("s", 1)));
  schema_->endConnections();
  int failures = 0;
  for (int64_t seq = 2; seq <= 10; ++seq) {
    try {
      if (!store->appendUpdate(update("s", seq))) ADD_FAILURE() << "seq " << seq << " refused";
    } catch (const StoreError&) {
      ++failures;
      --seq;  // not stored: the caller retries (hatpd answers 500 and the client retries)
    }
    ASSERT_LE(failures, 5);
  }
  EXPECT_GE(failures, 1) << "the connection was not ended: the test tested nothing";
  EXPECT_LE(failures, 4);  // at most one per pooled connection
  EXPECT_EQ(seqs(store->updates("s", 0)), (std::vector<int64_t>{1, 2, 3, 4, 5, 6, 7, 8, 9, 10}));
}

TEST_F(PostgresStoreTest, TextWithNulIsRefusedNotCut) {
  auto store = open();
  EXPECT_THROW(store->putSession({"s\0x"s, "d", json::object(), 0}), StoreError);
  EXPECT_TRUE(store->sessions().empty());
}

TEST_F(PostgresStoreTest, AcknowledgedUpdatesSurviveKill9) {
  std::string url = schema_->url();
  checkAcknowledgedUpdatesSurviveKill9([url] { return openPostgresStore(url); });
}

}  // namespace
}  // namespace hatp::server
