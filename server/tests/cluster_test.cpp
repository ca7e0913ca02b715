// Nodes and session leases (cluster.hpp) against a real PostgreSQL server (pg_test_server.hpp):
// one owner at a time, renewal, take-over on expiry with a new epoch, fencing (a node stops
// trusting its lease before the database lets another take it), id blocks that two nodes
// never share, and the schema migration that added the tables.
#include "hatp/server/cluster.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <mutex>
#include <thread>
#include <vector>

#include "hatp/server/pg_store.hpp"
#include "pg_test_server.hpp"

namespace hatp::server {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

class ClusterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    HATP_REQUIRE_PG();
    schema_ = std::make_unique<testing::PgSchema>();
    store_ = openPostgresStore(schema_->url());
  }
  // Long enough that a heartbeat delayed by a loaded machine does not cost the lease.
  std::unique_ptr<Cluster> node(const std::string& id, int64_t leaseMs = 3000) {
    return std::make_unique<Cluster>(schema_->url(), ClusterConfig{id, "127.0.0.1:" + id, leaseMs});
  }
  void session(const std::string& id) { store_->putSession({id, "d", {{"n", 1}}, 1}); }
  // Records the sessions a node adopts.
  struct Adopted {
    std::mutex mu;
    std::vector<std::string> ids;
    std::function<void(const std::string&)> callback() {
      return [this](const std::string& id) {
        std::lock_guard lock(mu);
        ids.push_back(id);
      };
    }
    std::vector<std::string> get() {
      std::lock_guard lock(mu);
      return ids;
    }
  };
  std::unique_ptr<testing::PgSchema> schema_;
  std::unique_ptr<Store> store_;
};

TEST_F(ClusterTest, OneOwnerAndRedirectsToIt) {
  auto a = node("1001", 1000), b = node("1002", 1000);
  Adopted adoptedA, adoptedB;
  a->start(adoptedA.callback());
  b->start(adoptedB.callback());
  session("s1");
  a->created("s1");
  EXPECT_TRUE(a->owns("s1"));
  EXPECT_FALSE(b->owns("s1"));
  EXPECT_EQ(a->servedElsewhere("s1"), std::nullopt);
  EXPECT_EQ(b->servedElsewhere("s1"), std::optional<std::string>("http://127.0.0.1:1001"));
  // An unknown session is nobody's: the route answers 404.
  EXPECT_EQ(b->servedElsewhere("nope"), std::nullopt);
  EXPECT_FALSE(b->owns("nope"));

  auto view = b->describe();
  ASSERT_EQ(view["nodes"].size(), 2u) << view.dump();
  EXPECT_EQ(view["nodes"][0]["node_id"], "1001");
  EXPECT_TRUE(view["nodes"][0]["alive"].get<bool>());
  EXPECT_EQ(view["nodes"][0]["leases"], 1);
  ASSERT_EQ(view["leases"].size(), 1u);
  EXPECT_EQ(view["leases"][0]["session"], "s1");
  EXPECT_EQ(view["leases"][0]["node_id"], "1001");
  EXPECT_EQ(view["leases"][0]["epoch"], 1);
  auto health = a->health();
  EXPECT_EQ(health["node_id"], "1001");
  EXPECT_EQ(health["owned_sessions"], nlohmann::json::array({"s1"}));
  EXPECT_EQ(health["database"]["state"], "ok");

  // Heartbeats keep the lease in the database for several lease times: b, which would take an
  // expired lease, is still sent to a, and the epoch has not moved.
  std::this_thread::sleep_for(3500ms);
  EXPECT_EQ(b->servedElsewhere("s1"), std::optional<std::string>("http://127.0.0.1:1001"));
  EXPECT_EQ(b->describe()["leases"][0]["epoch"], 1);
  EXPECT_TRUE(adoptedA.get().empty());
  EXPECT_TRUE(adoptedB.get().empty());
}

// The owner stops renewing (as if its database connection were cut): it stops trusting its
// lease before the other node can take it, so the two never both serve the session; the other
// node then takes it with the next epoch and reloads it.
TEST_F(ClusterTest, TakeOverAfterExpiryNeverTwoOwners) {
  auto a = node("1001", 600), b = node("1002", 600);
  Adopted adopted;
  a->start(nullptr);
  b->start(adopted.callback());
  session("s1");
  a->created("s1");
  a->stop();  // no more heartbeats
  auto t0 = Clock::now();
  Clock::time_point aStopped{}, bTook{};
  while (Clock::now() - t0 < 5s && bTook == Clock::time_point{}) {
    bool aOwns = a->owns("s1");
    bool bOwns = !b->servedElsewhere("s1").has_value();  // takes it once it is free
    ASSERT_FALSE(aOwns && bOwns) << "two owners";
    if (!aOwns && aStopped == Clock::time_point{}) aStopped = Clock::now();
    if (bOwns) bTook = Clock::now();
    std::this_thread::sleep_for(5ms);
  }
  ASSERT_NE(bTook, Clock::time_point{}) << "b never took the session";
  EXPECT_LT(aStopped, bTook);
  // After the lease time (600 ms from the last renewal), within a few heartbeat periods.
  auto took = std::chrono::duration_cast<std::chrono::milliseconds>(bTook - t0).count();
  EXPECT_LE(took, 3000) << "taken over after " << took << " ms";
  EXPECT_EQ(adopted.get(), std::vector<std::string>{"s1"});
  auto leases = b->describe()["leases"];
  ASSERT_EQ(leases.size(), 1u);
  EXPECT_EQ(leases[0]["node_id"], "1002");
  EXPECT_EQ(leases[0]["epoch"], 2);
  // The old owner, back, finds it lost and redirects to the new one.
  EXPECT_TRUE(a->heartbeat());
  EXPECT_FALSE(a->owns("s1"));
  EXPECT_EQ(a->servedElsewhere("s1"), std::optional<std::string>("http://127.0.0.1:1002"));
}

TEST_F(ClusterTest, HeartbeatTakesUnleasedSessionsAndSharesThem) {
  for (int i = 0; i < 6; ++i) session("s" + std::to_string(i));
  auto a = node("1001", 3000), b = node("1002", 3000);
  Adopted adoptedA, adoptedB;
  // Both registered before either takes any, so that they share.
  a->start(adoptedA.callback());
  b->start(adoptedB.callback());
  for (int i = 0; i < 3; ++i) {
    a->heartbeat();
    b->heartbeat();
  }
  auto ownedA = a->owned(), ownedB = b->owned();
  EXPECT_EQ(ownedA.size() + ownedB.size(), 6u);
  for (const auto& s : ownedA) EXPECT_FALSE(ownedB.count(s)) << s << " owned twice";
  EXPECT_GE(ownedA.size(), 2u);
  EXPECT_GE(ownedB.size(), 2u);
  EXPECT_EQ(adoptedA.get().size(), ownedA.size());
  EXPECT_EQ(adoptedB.get().size(), ownedB.size());
}

TEST_F(ClusterTest, CleanShutdownReleasesAtOnce) {
  auto a = node("1001", 60000), b = node("1002", 60000);
  a->start(nullptr);
  b->start(nullptr);
  session("s1");
  a->created("s1");
  EXPECT_EQ(b->servedElsewhere("s1"), std::optional<std::string>("http://127.0.0.1:1001"));
  a->stop();
  a->releaseAll();
  EXPECT_FALSE(a->owns("s1"));
  EXPECT_EQ(b->servedElsewhere("s1"), std::nullopt);  // no 60 s wait
  EXPECT_TRUE(b->owns("s1"));
}

TEST_F(ClusterTest, LostConnectionsAreReportedThenReconnected) {
  auto a = node("1001");
  a->start(nullptr);
  session("s1");
  a->created("s1");
  ASSERT_TRUE(a->owns("s1"));
  // The server ends the node's connections (a restart of PostgreSQL, a network cut).
  schema_->endConnections();
  // The next heartbeat fails (its connection is gone) and reports the database state; the
  // one after reconnects.
  EXPECT_FALSE(a->heartbeat());
  EXPECT_EQ(a->health()["database"]["state"], "unreachable");
  EXPECT_TRUE(a->heartbeat());
  EXPECT_EQ(a->health()["database"]["state"], "ok");
  EXPECT_TRUE(a->owns("s1"));
}

TEST_F(ClusterTest, IdBlocksOfTwoNodesNeverOverlap) {
  auto other = openPostgresStore(schema_->url());
  std::vector<uint64_t> a, b;
  std::thread ta([&] {
    for (int i = 0; i < 50; ++i) a.push_back(store_->reserveIds(1, 64));
  });
  std::thread tb([&] {
    for (int i = 0; i < 50; ++i) b.push_back(other->reserveIds(1, 64));
  });
  ta.join();
  tb.join();
  std::vector<uint64_t> all = a;
  all.insert(all.end(), b.begin(), b.end());
  std::sort(all.begin(), all.end());
  for (size_t i = 1; i < all.size(); ++i) ASSERT_GE(all[i], all[i - 1] + 64) << "blocks overlap";
  EXPECT_EQ(store_->idCeiling(), all.back() + 64);
}

// A database made before the cluster tables (schema version 1) is migrated to the current
// version on open, its data kept.
TEST_F(ClusterTest, VersionOneIsMigrated) {
  store_->putDomain({"d1", "n", "s", 1});
  store_.reset();
  schema_->exec(
      "DROP TABLE nodes; DROP TABLE leases; DROP TABLE snapshots; DELETE FROM schema_version "
      "WHERE version > 1");
  store_ = openPostgresStore(schema_->url());
  EXPECT_EQ(schema_->exec("SELECT max(version) FROM schema_version"),
            std::to_string(postgresSchemaVersion()));
  EXPECT_EQ(store_->domains().size(), 1u);
  auto a = node("1001");
  a->start(nullptr);
  EXPECT_EQ(a->describe()["nodes"].size(), 1u);
}

}  // namespace
}  // namespace hatp::server
