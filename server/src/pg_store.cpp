// PostgreSQL implementation of Store (store.hpp, pg_store.hpp), on libpq.
//
// Durability. Every call that changes something returns after PostgreSQL committed it; with the
// server's default synchronous_commit=on the commit's WAL record has been flushed to disk, so
// an acknowledged change survives a crash of hatpd, of PostgreSQL, and a power loss of the
// database host. Group commit (appendUpdates) is one transaction and one round trip (libpq's
// pipeline mode): all of the group or none.
//
// Never applied twice. The journal's primary key is (session_id, seq): PostgreSQL itself
// refuses a second row for a sequence number, also when two hatpd processes append the same
// update at once (INSERT ... ON CONFLICT DO NOTHING waits for the other transaction and then
// reports that it inserted nothing), so the in-memory sequence checks are not the only guard.
//
// Schema. Tables live in the connection's current schema (the first existing one of its
// search_path: `public` unless the connection string sets `options=-csearch_path=...`). The
// table schema_version lists the migrations applied; opening applies the missing ones in order
// in one transaction under an advisory lock, so that several nodes starting at once on an empty
// database migrate it once. A schema that holds tables but no schema_version (another
// application's) or a newer version than this build knows is refused and left untouched.
//
// Text. JSON is stored as its text (as in SQLite) so that it reads back exactly as written:
// jsonb would reorder keys and rewrite numbers. A domain's source is bytea: PostgreSQL text
// cannot hold a NUL byte, and a HATP file may.
//
// Concurrency. A pool of connections (PostgresStoreOptions::connections); each call borrows one.
// A connection that broke (server restart, network) fails the call that found it broken and is
// reconnected by the next borrower.
#include "hatp/server/pg_store.hpp"

#include <spdlog/spdlog.h>

#include <chrono>
#include <iterator>

#include "pg_connection.hpp"

namespace hatp::server {

namespace {

using nlohmann::json;
using pg::Param;

// The advisory lock key of migrations ("HATP").
constexpr int64_t kMigrationLock = 0x48415450;

struct Migration {
  const char* description;
  const char* sql;
};

// Append only: a migration, once released, is never edited (databases in the field have it).
constexpr Migration kMigrations[] = {
    {"domains, sessions, the update journal, plans, counters", R"sql(
CREATE TABLE domains(
  ord bigint GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  id text NOT NULL UNIQUE,
  name text NOT NULL,
  source bytea NOT NULL,
  created_ms bigint NOT NULL
);
CREATE TABLE sessions(
  ord bigint GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  id text NOT NULL UNIQUE,
  domain_id text NOT NULL,
  spec text NOT NULL,
  created_ms bigint NOT NULL
);
CREATE TABLE updates(
  session_id text NOT NULL,
  seq bigint NOT NULL,
  body text NOT NULL,
  received_ms bigint NOT NULL,
  PRIMARY KEY(session_id, seq)
);
CREATE TABLE plans(
  ord bigint GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  id text NOT NULL UNIQUE,
  session_id text NOT NULL,
  record text NOT NULL,
  updated_ms bigint NOT NULL
);
CREATE INDEX plans_by_session ON plans(session_id, ord);
CREATE TABLE meta(
  key text PRIMARY KEY,
  value bigint NOT NULL
);
)sql"},
    {"cluster: nodes and session leases", R"sql(
CREATE TABLE nodes(
  node_id text PRIMARY KEY,
  advertise text NOT NULL,
  started_at timestamptz NOT NULL,
  heartbeat_at timestamptz NOT NULL
);
CREATE TABLE leases(
  session_id text PRIMARY KEY,
  node_id text NOT NULL,
  epoch bigint NOT NULL,
  acquired_at timestamptz NOT NULL,
  expires_at timestamptz NOT NULL
);
CREATE INDEX leases_by_node ON leases(node_id);
)sql"},
    {"session snapshots", R"sql(
CREATE TABLE snapshots(
  session_id text PRIMARY KEY,
  seq bigint NOT NULL,
  state text NOT NULL,
  geometry bytea NOT NULL,
  created_ms bigint NOT NULL
);
)sql"},
};
constexpr int kSchemaVersion = static_cast<int>(std::size(kMigrations));

const std::vector<pg::Statement> kStatements = {
    {"put_domain",
     "INSERT INTO domains(id, name, source, created_ms) VALUES($1, $2, $3, $4) "
     "ON CONFLICT(id) DO UPDATE SET name = excluded.name, source = excluded.source, "
     "created_ms = excluded.created_ms"},
    {"delete_domain", "DELETE FROM domains WHERE id = $1"},
    {"list_domains", "SELECT id, name, source, created_ms FROM domains ORDER BY ord"},
    {"put_session",
     "INSERT INTO sessions(id, domain_id, spec, created_ms) VALUES($1, $2, $3, $4) "
     "ON CONFLICT(id) DO UPDATE SET domain_id = excluded.domain_id, spec = excluded.spec, "
     "created_ms = excluded.created_ms"},
    {"delete_session", "DELETE FROM sessions WHERE id = $1"},
    {"delete_session_updates", "DELETE FROM updates WHERE session_id = $1"},
    {"delete_session_plans", "DELETE FROM plans WHERE session_id = $1"},
    {"delete_session_lease", "DELETE FROM leases WHERE session_id = $1"},
    {"list_sessions", "SELECT id, domain_id, spec, created_ms FROM sessions ORDER BY ord"},
    // DO NOTHING names the primary key: any other failure is still an error.
    {"append_update",
     "INSERT INTO updates(session_id, seq, body, received_ms) VALUES($1, $2, $3, $4) "
     "ON CONFLICT(session_id, seq) DO NOTHING"},
    {"list_updates",
     "SELECT seq, body, received_ms FROM updates WHERE session_id = $1 AND seq > $2 "
     "ORDER BY seq"},
    {"list_updates_page",
     "SELECT seq, body, received_ms FROM updates WHERE session_id = $1 AND seq > $2 "
     "ORDER BY seq LIMIT $3"},
    {"delete_updates",
     "DELETE FROM updates WHERE session_id = $1 AND seq IN (SELECT seq FROM updates WHERE "
     "session_id = $1 AND seq <= $2 ORDER BY seq LIMIT $3)"},
    {"last_seq", "SELECT coalesce(max(seq), 0) FROM updates WHERE session_id = $1"},
    {"put_snapshot",
     "INSERT INTO snapshots(session_id, seq, state, geometry, created_ms) VALUES($1, $2, $3, $4, "
     "$5) ON CONFLICT(session_id) DO UPDATE SET seq = excluded.seq, state = excluded.state, "
     "geometry = excluded.geometry, created_ms = excluded.created_ms"},
    {"get_snapshot",
     "SELECT seq, state, geometry, created_ms FROM snapshots WHERE session_id = $1"},
    {"delete_session_snapshot", "DELETE FROM snapshots WHERE session_id = $1"},
    {"delete_plan", "DELETE FROM plans WHERE id = $1"},
    {"put_plan",
     "INSERT INTO plans(id, session_id, record, updated_ms) VALUES($1, $2, $3, $4) "
     "ON CONFLICT(id) DO UPDATE SET session_id = excluded.session_id, record = excluded.record, "
     "updated_ms = excluded.updated_ms"},
    {"get_plan", "SELECT id, session_id, record, updated_ms FROM plans WHERE id = $1"},
    {"list_plans",
     "SELECT id, session_id, record, updated_ms FROM plans WHERE session_id = $1 ORDER BY ord"},
    {"get_meta", "SELECT value FROM meta WHERE key = $1"},
    // The new ceiling: past `from` and past the old ceiling by `count`.
    {"reserve_ids",
     "INSERT INTO meta(key, value) VALUES($1, $2::bigint + $3::bigint) ON CONFLICT(key) DO "
     "UPDATE SET value = greatest(meta.value, $2::bigint) + $3::bigint RETURNING value"},
    {"raise_meta",
     "INSERT INTO meta(key, value) VALUES($1, $2) ON CONFLICT(key) DO UPDATE SET value = "
     "greatest(meta.value, excluded.value)"},
};

std::string toText(const json& j, const char* op) {
  if (j.is_discarded()) throw StoreError(std::string(op) + ": cannot store a discarded JSON value");
  try {
    return j.dump();
  } catch (const json::exception& e) {
    throw StoreError(std::string(op) + ": cannot store JSON: " + e.what());
  }
}

json fromText(const std::string& text, const char* op) {
  try {
    return json::parse(text);
  } catch (const json::exception& e) {
    throw StoreError(std::string(op) + ": corrupt JSON in the database: " + e.what());
  }
}

// Creates or migrates the schema on `c` (see the top of the file).
void migrate(pg::Connection& c, const std::string& where) {
  const char* op = "openPostgresStore";
  pg::Transaction tx(c, op);
  c.exec(op, "SELECT pg_advisory_xact_lock(" + std::to_string(kMigrationLock) + ")");
  pg::Result schema = c.exec(op, "SELECT current_schema()");
  if (schema.isNull(0, 0))
    throw StoreError("openPostgresStore: " + where +
                     ": no schema of the connection's search_path exists (create it, or drop "
                     "search_path from the connection string)");
  std::string name = schema.text(0, 0);
  pg::Result tables = c.exec(op,
                             "SELECT count(*), count(*) FILTER (WHERE tablename = "
                             "'schema_version') FROM pg_tables WHERE schemaname = "
                             "current_schema()");
  if (tables.integer(0, 1) == 0) {
    if (tables.integer(0, 0) != 0)
      throw StoreError("openPostgresStore: " + where + ": schema '" + name + "' holds " +
                       tables.text(0, 0) +
                       " tables but no schema_version: not a hatp store (use a database or a "
                       "search_path of its own)");
    c.exec(op,
           "CREATE TABLE schema_version(version integer PRIMARY KEY, description text NOT NULL, "
           "applied_at timestamptz NOT NULL DEFAULT now())");
  }
  int64_t version =
      c.exec(op, "SELECT coalesce(max(version), 0) FROM schema_version").integer(0, 0);
  if (version > kSchemaVersion)
    throw StoreError("openPostgresStore: " + where + ": schema '" + name + "' has version " +
                     std::to_string(version) + ", newer than this build supports (" +
                     std::to_string(kSchemaVersion) + ")");
  for (int64_t v = version; v < kSchemaVersion; ++v) {
    c.exec(op, kMigrations[v].sql);
    std::string n = std::to_string(v + 1);
    std::string d = kMigrations[v].description;
    pg::Result r(PQexecParams(
        c.raw(), "INSERT INTO schema_version(version, description) VALUES($1, $2)", 2, nullptr,
        std::vector<const char*>{n.c_str(), d.c_str()}.data(), nullptr, nullptr, 0));
    if (PQresultStatus(r.get()) != PGRES_COMMAND_OK) c.fail(op, r.get());
  }
  tx.commit();
  if (version != kSchemaVersion)
    spdlog::info("postgresql store {}: schema '{}' migrated from version {} to {}", where, name,
                 version, kSchemaVersion);
}

class PostgresStore final : public Store {
 public:
  PostgresStore(const std::string& conninfo, const PostgresStoreOptions& options)
      : where_(pg::redacted(conninfo)) {
    // Migrate on a connection without prepared statements (they need the tables), then open
    // the pool proper.
    {
      pg::Connection first(conninfo, noStatements_);
      migrate(first, where_);
    }
    pool_ = std::make_unique<pg::Pool>(conninfo, kStatements, options.connections);
    pool_->borrow();  // fail now, not at the first request, if the statements do not prepare
  }

  void putDomain(const StoredDomain& d) override {
    std::string created = std::to_string(d.createdMs);
    pool_->borrow()->run("putDomain", "put_domain",
                         {d.id, d.name, Param::bytes(d.source), created});
  }
  bool deleteDomain(const std::string& id) override {
    return pool_->borrow()->run("deleteDomain", "delete_domain", {id}).affected() > 0;
  }
  std::vector<StoredDomain> domains() override {
    pg::Result r = pool_->borrow()->run("domains", "list_domains");
    std::vector<StoredDomain> out;
    for (int i = 0; i < r.rows(); ++i)
      out.push_back({r.text(i, 0), r.text(i, 1), r.bytes(i, 2), r.integer(i, 3)});
    return out;
  }

  void putSession(const StoredSession& s) override {
    std::string spec = toText(s.spec, "putSession");
    std::string created = std::to_string(s.createdMs);
    pool_->borrow()->run("putSession", "put_session", {s.id, s.domainId, spec, created});
  }
  bool deleteSession(const std::string& id) override {
    const char* op = "deleteSession";
    auto c = pool_->borrow();
    pg::Transaction tx(*c, op);
    c->run(op, "delete_session_updates", {id});
    c->run(op, "delete_session_plans", {id});
    c->run(op, "delete_session_lease", {id});
    c->run(op, "delete_session_snapshot", {id});
    bool existed = c->run(op, "delete_session", {id}).affected() > 0;
    tx.commit();
    return existed;
  }
  std::vector<StoredSession> sessions() override {
    pg::Result r = pool_->borrow()->run("sessions", "list_sessions");
    std::vector<StoredSession> out;
    for (int i = 0; i < r.rows(); ++i)
      out.push_back(
          {r.text(i, 0), r.text(i, 1), fromText(r.text(i, 2), "sessions"), r.integer(i, 3)});
    return out;
  }

  bool appendUpdate(const StoredUpdate& u) override {
    std::string body = toText(u.body, "appendUpdate");
    std::string seq = std::to_string(u.seq), received = std::to_string(u.receivedMs);
    return pool_->borrow()
               ->run("appendUpdate", "append_update", {u.sessionId, seq, body, received})
               .affected() > 0;
  }
  // One round trip and one transaction for the group (pipeline mode): a group of 100 costs
  // one commit, not 100 (store_bench).
  std::vector<bool> appendUpdates(const std::vector<StoredUpdate>& us) override {
    const char* op = "appendUpdates";
    if (us.empty()) return {};
    std::vector<std::string> bodies, seqs, received;
    for (const auto& u : us) {
      bodies.push_back(toText(u.body, op));
      seqs.push_back(std::to_string(u.seq));
      received.push_back(std::to_string(u.receivedMs));
    }
    std::vector<std::vector<Param>> rows;
    for (size_t i = 0; i < us.size(); ++i)
      rows.push_back({us[i].sessionId, seqs[i], bodies[i], received[i]});
    std::vector<int64_t> affected = pool_->borrow()->runAll(op, "append_update", rows);
    std::vector<bool> out;
    for (int64_t n : affected) out.push_back(n > 0);
    return out;
  }
  std::vector<StoredUpdate> updates(const std::string& sessionId, int64_t afterSeq) override {
    std::string after = std::to_string(afterSeq);
    pg::Result r = pool_->borrow()->run("updates", "list_updates", {sessionId, after});
    std::vector<StoredUpdate> out;
    out.reserve(static_cast<size_t>(r.rows()));
    for (int i = 0; i < r.rows(); ++i)
      out.push_back(
          {sessionId, r.integer(i, 0), fromText(r.text(i, 1), "updates"), r.integer(i, 2)});
    return out;
  }
  std::vector<StoredUpdate> updatesPage(const std::string& sessionId, int64_t afterSeq,
                                        size_t limit) override {
    std::string after = std::to_string(afterSeq), n = std::to_string(limit);
    pg::Result r = pool_->borrow()->run("updatesPage", "list_updates_page", {sessionId, after, n});
    std::vector<StoredUpdate> out;
    out.reserve(static_cast<size_t>(r.rows()));
    for (int i = 0; i < r.rows(); ++i)
      out.push_back(
          {sessionId, r.integer(i, 0), fromText(r.text(i, 1), "updatesPage"), r.integer(i, 2)});
    return out;
  }
  size_t deleteUpdates(const std::string& sessionId, int64_t uptoSeq, size_t limit) override {
    std::string upto = std::to_string(uptoSeq), n = std::to_string(limit);
    return static_cast<size_t>(
        pool_->borrow()->run("deleteUpdates", "delete_updates", {sessionId, upto, n}).affected());
  }
  // One statement: PostgreSQL replaces the row atomically.
  void putSnapshot(const StoredSnapshot& snap) override {
    std::string state = toText(snap.state, "putSnapshot");
    std::string seq = std::to_string(snap.seq), created = std::to_string(snap.createdMs);
    pool_->borrow()->run("putSnapshot", "put_snapshot",
                         {snap.sessionId, seq, state, Param::bytes(snap.geometry), created});
  }
  std::optional<StoredSnapshot> snapshot(const std::string& sessionId) override {
    pg::Result r = pool_->borrow()->run("snapshot", "get_snapshot", {sessionId});
    if (r.rows() == 0) return std::nullopt;
    return StoredSnapshot{sessionId, r.integer(0, 0), fromText(r.text(0, 1), "snapshot"),
                          r.bytes(0, 2), r.integer(0, 3)};
  }
  size_t deletePlans(const std::vector<std::string>& ids) override {
    const char* op = "deletePlans";
    auto c = pool_->borrow();
    pg::Transaction tx(*c, op);
    size_t n = 0;
    for (const auto& id : ids) n += static_cast<size_t>(c->run(op, "delete_plan", {id}).affected());
    tx.commit();
    return n;
  }
  int64_t lastSeq(const std::string& sessionId) override {
    return pool_->borrow()->run("lastSeq", "last_seq", {sessionId}).integer(0, 0);
  }

  void putPlan(const StoredPlan& p) override {
    std::string record = toText(p.record, "putPlan");
    std::string updated = std::to_string(p.updatedMs);
    pool_->borrow()->run("putPlan", "put_plan", {p.id, p.sessionId, record, updated});
  }
  std::optional<StoredPlan> plan(const std::string& id) override {
    pg::Result r = pool_->borrow()->run("plan", "get_plan", {id});
    if (r.rows() == 0) return std::nullopt;
    return StoredPlan{r.text(0, 0), r.text(0, 1), fromText(r.text(0, 2), "plan"), r.integer(0, 3)};
  }
  std::vector<StoredPlan> plans(const std::string& sessionId) override {
    pg::Result r = pool_->borrow()->run("plans", "list_plans", {sessionId});
    std::vector<StoredPlan> out;
    for (int i = 0; i < r.rows(); ++i)
      out.push_back({r.text(i, 0), r.text(i, 1), fromText(r.text(i, 2), "plans"), r.integer(i, 3)});
    return out;
  }

  uint64_t idCeiling() override {
    static const std::string key = "id_ceiling";
    pg::Result r = pool_->borrow()->run("idCeiling", "get_meta", {key});
    return r.rows() ? static_cast<uint64_t>(r.integer(0, 0)) : 0;
  }
  // Atomic in the database: two nodes reserving at once get two blocks.
  uint64_t reserveIds(uint64_t next, uint64_t count) override {
    static const std::string key = "id_ceiling";
    std::string from = std::to_string(static_cast<int64_t>(next));
    std::string n = std::to_string(static_cast<int64_t>(count));
    pg::Result r = pool_->borrow()->run("reserveIds", "reserve_ids", {key, from, n});
    return static_cast<uint64_t>(r.integer(0, 0)) - count;
  }
  void raiseIdCeiling(uint64_t ceiling) override {
    static const std::string key = "id_ceiling";
    std::string value = std::to_string(static_cast<int64_t>(ceiling));
    pool_->borrow()->run("raiseIdCeiling", "raise_meta", {key, value});
  }

 private:
  std::string where_;
  const std::vector<pg::Statement> noStatements_;
  std::unique_ptr<pg::Pool> pool_;
};

}  // namespace

bool isPostgresUri(const std::string& text) {
  return text.rfind("postgresql://", 0) == 0 || text.rfind("postgres://", 0) == 0;
}

std::string redactedConninfo(const std::string& conninfo) {
  return pg::redacted(conninfo);
}

int postgresSchemaVersion() {
  return kSchemaVersion;
}

std::unique_ptr<Store> openPostgresStore(const std::string& conninfo,
                                         const PostgresStoreOptions& options) {
  return std::make_unique<PostgresStore>(conninfo, options);
}

}  // namespace hatp::server
