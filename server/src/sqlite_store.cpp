// SQLite implementation of Store (see store.hpp), on the SQLite C API.
//
// Durability. The database runs in WAL mode with synchronous=NORMAL. A commit has been written
// to the WAL file (so it is in the OS page cache) before the call returns, so a process crash
// (kill -9, abort, an OOM kill) loses nothing that was acknowledged: that is the guarantee the
// interface promises. A power loss or a kernel crash may lose the last transactions committed
// since the last WAL sync (checkpoint), without corrupting the database. Setting the
// environment variable HATP_SQLITE_SYNC=FULL makes every commit fsync the WAL and so survive
// power loss too, at the cost measured by server/tests/store_bench.cpp.
//
// Concurrency. One connection, used under a mutex; every statement is prepared once and reused.
//
// Order. Domains, sessions and plans carry an `ord INTEGER PRIMARY KEY` assigned on first
// insertion; listings sort by it. Replacing a record (upsert) keeps its place. An explicit
// INTEGER PRIMARY KEY is used rather than the implicit rowid because VACUUM may renumber the
// latter.
//
// Schema. `PRAGMA user_version` holds the schema version and `PRAGMA application_id` marks the
// file as a hatp store. kMigrations[v] upgrades version v to v + 1, inside the transaction that
// opens the store; a file with a newer version than this build knows is refused.
#include <sqlite3.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <iterator>
#include <mutex>
#include <system_error>

#include "hatp/server/store.hpp"

namespace hatp::server {

namespace {

using nlohmann::json;

constexpr int kApplicationId = 0x48415450;  // "HATP"
constexpr int kBusyTimeoutMs = 5000;
constexpr const char* kJournalSizeLimit = "67108864";  // WAL truncated to 64 MiB after checkpoints

// kMigrations[v] takes the schema from version v to v + 1.
constexpr const char* kMigrations[] = {
    // 0 -> 1: the initial schema.
    R"sql(
CREATE TABLE domains(
  ord INTEGER PRIMARY KEY,
  id TEXT NOT NULL UNIQUE,
  name TEXT NOT NULL,
  source TEXT NOT NULL,
  created_ms INTEGER NOT NULL
);
CREATE TABLE sessions(
  ord INTEGER PRIMARY KEY,
  id TEXT NOT NULL UNIQUE,
  domain_id TEXT NOT NULL,
  spec TEXT NOT NULL,
  created_ms INTEGER NOT NULL
);
CREATE TABLE updates(
  session_id TEXT NOT NULL,
  seq INTEGER NOT NULL,
  body TEXT NOT NULL,
  received_ms INTEGER NOT NULL,
  PRIMARY KEY(session_id, seq)
);
CREATE TABLE plans(
  ord INTEGER PRIMARY KEY,
  id TEXT NOT NULL UNIQUE,
  session_id TEXT NOT NULL,
  record TEXT NOT NULL,
  updated_ms INTEGER NOT NULL
);
CREATE INDEX plans_by_session ON plans(session_id, ord);
)sql",
    // 1 -> 2: counters that must never go back (the id ceiling).
    R"sql(
CREATE TABLE meta(
  key TEXT PRIMARY KEY,
  value INTEGER NOT NULL
);
)sql",
};
constexpr int kSchemaVersion = static_cast<int>(std::size(kMigrations));

// The cached statements.
enum Stmt : int {
  kBegin,
  kCommit,
  kRollback,
  kPutDomain,
  kDeleteDomain,
  kListDomains,
  kPutSession,
  kDeleteSession,
  kListSessions,
  kAppendUpdate,
  kListUpdates,
  kLastSeq,
  kDeleteSessionUpdates,
  kPutPlan,
  kGetPlan,
  kListPlans,
  kDeleteSessionPlans,
  kGetMeta,
  kPutMeta,
  kStmtCount
};

constexpr const char* kSql[] = {
    "BEGIN IMMEDIATE",
    "COMMIT",
    "ROLLBACK",
    "INSERT INTO domains(id, name, source, created_ms) VALUES(?1, ?2, ?3, ?4) "
    "ON CONFLICT(id) DO UPDATE SET name = excluded.name, source = excluded.source, "
    "created_ms = excluded.created_ms",
    "DELETE FROM domains WHERE id = ?1",
    "SELECT id, name, source, created_ms FROM domains ORDER BY ord",
    "INSERT INTO sessions(id, domain_id, spec, created_ms) VALUES(?1, ?2, ?3, ?4) "
    "ON CONFLICT(id) DO UPDATE SET domain_id = excluded.domain_id, spec = excluded.spec, "
    "created_ms = excluded.created_ms",
    "DELETE FROM sessions WHERE id = ?1",
    "SELECT id, domain_id, spec, created_ms FROM sessions ORDER BY ord",
    // DO NOTHING covers the primary key only: any other constraint failure is still an error.
    "INSERT INTO updates(session_id, seq, body, received_ms) VALUES(?1, ?2, ?3, ?4) "
    "ON CONFLICT(session_id, seq) DO NOTHING",
    "SELECT seq, body, received_ms FROM updates WHERE session_id = ?1 AND seq > ?2 ORDER BY seq",
    "SELECT coalesce(max(seq), 0) FROM updates WHERE session_id = ?1",
    "DELETE FROM updates WHERE session_id = ?1",
    "INSERT INTO plans(id, session_id, record, updated_ms) VALUES(?1, ?2, ?3, ?4) "
    "ON CONFLICT(id) DO UPDATE SET session_id = excluded.session_id, record = excluded.record, "
    "updated_ms = excluded.updated_ms",
    "SELECT id, session_id, record, updated_ms FROM plans WHERE id = ?1",
    "SELECT id, session_id, record, updated_ms FROM plans WHERE session_id = ?1 ORDER BY ord",
    "DELETE FROM plans WHERE session_id = ?1",
    "SELECT value FROM meta WHERE key = ?1",
    "INSERT INTO meta(key, value) VALUES(?1, ?2) ON CONFLICT(key) DO UPDATE SET value = "
    "max(value, excluded.value)",
};
static_assert(std::size(kSql) == kStmtCount);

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

class SqliteStore final : public Store {
 public:
  explicit SqliteStore(const std::string& path);
  ~SqliteStore() override;
  SqliteStore(const SqliteStore&) = delete;
  SqliteStore& operator=(const SqliteStore&) = delete;

  void putDomain(const StoredDomain& d) override;
  bool deleteDomain(const std::string& id) override;
  std::vector<StoredDomain> domains() override;
  void putSession(const StoredSession& s) override;
  bool deleteSession(const std::string& id) override;
  std::vector<StoredSession> sessions() override;
  bool appendUpdate(const StoredUpdate& u) override;
  std::vector<bool> appendUpdates(const std::vector<StoredUpdate>& us) override;
  std::vector<StoredUpdate> updates(const std::string& sessionId, int64_t afterSeq) override;
  int64_t lastSeq(const std::string& sessionId) override;
  uint64_t idCeiling() override;
  void raiseIdCeiling(uint64_t ceiling) override;
  void putPlan(const StoredPlan& p) override;
  std::optional<StoredPlan> plan(const std::string& id) override;
  std::vector<StoredPlan> plans(const std::string& sessionId) override;

  [[noreturn]] void fail(const char* op, int rc) const {
    throw StoreError(std::string(op) + ": " + (db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc)) +
                     " (sqlite code " + std::to_string(rc) + ", database " + path_ + ")");
  }
  sqlite3* db() const { return db_; }
  sqlite3_stmt* stmt(Stmt s) const { return stmts_[s]; }

 private:
  void close() noexcept;
  void exec(const char* sql, const char* op);
  int64_t pragmaInt(const char* name, const char* op);
  std::string pragmaText(const char* sql, const char* op);
  int64_t checkIdentity();  // the schema version; throws for foreign or newer files
  void migrate();

  std::string path_;
  sqlite3* db_ = nullptr;
  std::array<sqlite3_stmt*, kStmtCount> stmts_{};
  std::mutex mu_;
};

// One use of a cached statement: binds, steps, reads columns, and always resets it on the way
// out so that no read transaction stays open and no binding outlives its string.
class Query {
 public:
  Query(const SqliteStore& store, Stmt s, const char* op)
      : store_(store), st_(store.stmt(s)), op_(op) {}
  ~Query() {
    sqlite3_reset(st_);
    sqlite3_clear_bindings(st_);
  }
  Query(const Query&) = delete;
  Query& operator=(const Query&) = delete;

  // The string must stay alive until the query is done (SQLITE_STATIC).
  Query& bind(int i, const std::string& v) {
    check(sqlite3_bind_text64(st_, i, v.data(), v.size(), SQLITE_STATIC, SQLITE_UTF8));
    return *this;
  }
  Query& bind(int i, int64_t v) {
    check(sqlite3_bind_int64(st_, i, v));
    return *this;
  }
  // True when a row is available, false when the statement is done.
  bool step() {
    int rc = sqlite3_step(st_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    store_.fail(op_, rc);
  }
  void run() {
    while (step()) {
    }
  }
  std::string text(int col) const {
    auto* p = reinterpret_cast<const char*>(sqlite3_column_text(st_, col));
    int n = sqlite3_column_bytes(st_, col);
    return p ? std::string(p, static_cast<size_t>(n)) : std::string();
  }
  int64_t integer(int col) const { return sqlite3_column_int64(st_, col); }
  json jsonColumn(int col) const { return fromText(text(col), op_); }

 private:
  void check(int rc) const {
    if (rc != SQLITE_OK) store_.fail(op_, rc);
  }
  const SqliteStore& store_;
  sqlite3_stmt* st_;
  const char* op_;
};

// BEGIN IMMEDIATE ... COMMIT, rolled back when left without commit().
class Transaction {
 public:
  Transaction(const SqliteStore& store, const char* op) : store_(store), op_(op) {
    Query(store_, kBegin, op_).run();
  }
  ~Transaction() {
    if (done_ || sqlite3_get_autocommit(store_.db())) return;
    sqlite3_stmt* st = store_.stmt(kRollback);
    sqlite3_step(st);  // nothing more to do if even this fails
    sqlite3_reset(st);
  }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit() {
    Query(store_, kCommit, op_).run();
    done_ = true;
  }

 private:
  const SqliteStore& store_;
  const char* op_;
  bool done_ = false;
};

std::string synchronousMode() {
  const char* env = std::getenv("HATP_SQLITE_SYNC");
  std::string mode = env && *env ? env : "NORMAL";
  std::transform(mode.begin(), mode.end(), mode.begin(),
                 [](unsigned char c) { return static_cast<char>(std::toupper(c)); });
  if (mode != "NORMAL" && mode != "FULL" && mode != "EXTRA")
    throw StoreError("openSqliteStore: HATP_SQLITE_SYNC must be NORMAL, FULL or EXTRA, not '" +
                     mode + "'");
  return mode;
}

SqliteStore::SqliteStore(const std::string& path) : path_(path) {
  const char* op = "openSqliteStore";
  if (path.empty()) throw StoreError("openSqliteStore: empty database path");
  // SQLite creates the file but never its directory; say so plainly rather than "unable to open
  // database file".
  std::filesystem::path dir = std::filesystem::path(path).parent_path();
  std::error_code ec;
  if (!dir.empty() && !std::filesystem::is_directory(dir, ec))
    throw StoreError("openSqliteStore: directory '" + dir.string() + "' of database '" + path +
                     "' does not exist");
  std::string sync = synchronousMode();

  // NOMUTEX: the connection is only used under mu_. EXRESCODE: extended result codes.
  int flags =
      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX | SQLITE_OPEN_EXRESCODE;
  int rc = sqlite3_open_v2(path.c_str(), &db_, flags, nullptr);
  try {
    if (rc != SQLITE_OK) fail(op, rc);
    if (sqlite3_db_readonly(db_, "main") == 1)
      throw StoreError("openSqliteStore: database '" + path + "' is read-only");
    sqlite3_busy_timeout(db_, kBusyTimeoutMs);
    // Refuse foreign or newer files before changing anything in them (WAL mode is persistent).
    checkIdentity();
    std::string mode = pragmaText("PRAGMA journal_mode=WAL", op);
    if (mode != "wal")
      throw StoreError("openSqliteStore: cannot use WAL mode for '" + path +
                       "' (journal mode is '" + mode + "')");
    exec(("PRAGMA synchronous=" + sync).c_str(), op);
    exec((std::string("PRAGMA journal_size_limit=") + kJournalSizeLimit).c_str(), op);
    // The transaction statements come first in kSql: migrate() needs them, and the others
    // need the schema.
    for (int i = 0; i < kStmtCount; ++i) {
      if (i == kPutDomain) migrate();
      rc = sqlite3_prepare_v3(db_, kSql[i], -1, SQLITE_PREPARE_PERSISTENT, &stmts_[i], nullptr);
      if (rc != SQLITE_OK) fail(op, rc);
    }
  } catch (...) {
    close();
    throw;
  }
}

SqliteStore::~SqliteStore() {
  close();
}

void SqliteStore::close() noexcept {
  for (auto*& st : stmts_) {
    sqlite3_finalize(st);
    st = nullptr;
  }
  if (db_) sqlite3_close_v2(db_);
  db_ = nullptr;
}

void SqliteStore::exec(const char* sql, const char* op) {
  int rc = sqlite3_exec(db_, sql, nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) fail(op, rc);
}

std::string SqliteStore::pragmaText(const char* sql, const char* op) {
  sqlite3_stmt* st = nullptr;
  int rc = sqlite3_prepare_v2(db_, sql, -1, &st, nullptr);
  if (rc != SQLITE_OK) fail(op, rc);
  std::string out;
  rc = sqlite3_step(st);
  if (rc == SQLITE_ROW) {
    auto* p = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
    out = p ? p : "";
    rc = sqlite3_step(st);
  }
  if (rc != SQLITE_DONE) {
    std::string msg = sqlite3_errmsg(db_);
    sqlite3_finalize(st);
    throw StoreError(std::string(op) + ": " + msg + " (sqlite code " + std::to_string(rc) +
                     ", database " + path_ + ")");
  }
  sqlite3_finalize(st);
  return out;
}

int64_t SqliteStore::pragmaInt(const char* name, const char* op) {
  std::string text = pragmaText((std::string("PRAGMA ") + name).c_str(), op);
  return std::strtoll(text.c_str(), nullptr, 10);
}

int64_t SqliteStore::checkIdentity() {
  const char* op = "openSqliteStore";
  int64_t version = pragmaInt("user_version", op);
  int64_t appId = pragmaInt("application_id", op);
  if (version == 0) {
    if (pragmaText("SELECT count(*) FROM sqlite_schema", op) != "0")
      throw StoreError("openSqliteStore: '" + path_ +
                       "' is an SQLite database but not a hatp store (it has tables and no "
                       "schema version)");
  } else if (appId != kApplicationId) {
    throw StoreError("openSqliteStore: '" + path_ + "' is not a hatp store (application_id " +
                     std::to_string(appId) + ")");
  }
  if (version > kSchemaVersion)
    throw StoreError("openSqliteStore: '" + path_ + "' has schema version " +
                     std::to_string(version) + ", newer than this build supports (" +
                     std::to_string(kSchemaVersion) + ")");
  return version;
}

void SqliteStore::migrate() {
  const char* op = "openSqliteStore";
  Transaction tx(*this, op);  // IMMEDIATE: two processes opening a new file do not race
  int64_t version = checkIdentity();
  for (int64_t v = version; v < kSchemaVersion; ++v) exec(kMigrations[v], op);
  if (version != kSchemaVersion) {
    exec(("PRAGMA application_id=" + std::to_string(kApplicationId)).c_str(), op);
    exec(("PRAGMA user_version=" + std::to_string(kSchemaVersion)).c_str(), op);
  }
  tx.commit();
}

void SqliteStore::putDomain(const StoredDomain& d) {
  std::lock_guard lock(mu_);
  Query(*this, kPutDomain, "putDomain")
      .bind(1, d.id)
      .bind(2, d.name)
      .bind(3, d.source)
      .bind(4, d.createdMs)
      .run();
}

bool SqliteStore::deleteDomain(const std::string& id) {
  std::lock_guard lock(mu_);
  Query(*this, kDeleteDomain, "deleteDomain").bind(1, id).run();
  return sqlite3_changes(db_) > 0;
}

std::vector<StoredDomain> SqliteStore::domains() {
  std::lock_guard lock(mu_);
  std::vector<StoredDomain> out;
  Query q(*this, kListDomains, "domains");
  while (q.step()) out.push_back({q.text(0), q.text(1), q.text(2), q.integer(3)});
  return out;
}

void SqliteStore::putSession(const StoredSession& s) {
  std::string spec = toText(s.spec, "putSession");
  std::lock_guard lock(mu_);
  Query(*this, kPutSession, "putSession")
      .bind(1, s.id)
      .bind(2, s.domainId)
      .bind(3, spec)
      .bind(4, s.createdMs)
      .run();
}

bool SqliteStore::deleteSession(const std::string& id) {
  const char* op = "deleteSession";
  std::lock_guard lock(mu_);
  Transaction tx(*this, op);
  Query(*this, kDeleteSessionUpdates, op).bind(1, id).run();
  Query(*this, kDeleteSessionPlans, op).bind(1, id).run();
  Query(*this, kDeleteSession, op).bind(1, id).run();
  bool existed = sqlite3_changes(db_) > 0;
  tx.commit();
  return existed;
}

std::vector<StoredSession> SqliteStore::sessions() {
  std::lock_guard lock(mu_);
  std::vector<StoredSession> out;
  Query q(*this, kListSessions, "sessions");
  while (q.step()) out.push_back({q.text(0), q.text(1), q.jsonColumn(2), q.integer(3)});
  return out;
}

bool SqliteStore::appendUpdate(const StoredUpdate& u) {
  std::string body = toText(u.body, "appendUpdate");
  std::lock_guard lock(mu_);
  Query(*this, kAppendUpdate, "appendUpdate")
      .bind(1, u.sessionId)
      .bind(2, u.seq)
      .bind(3, body)
      .bind(4, u.receivedMs)
      .run();
  return sqlite3_changes(db_) > 0;
}

// One commit for the group: the commit, not the insert, is what costs (the DDS bridge applies
// what arrived together in one group).
std::vector<bool> SqliteStore::appendUpdates(const std::vector<StoredUpdate>& us) {
  std::vector<std::string> bodies;
  for (const auto& u : us) bodies.push_back(toText(u.body, "appendUpdates"));
  std::lock_guard lock(mu_);
  std::vector<bool> out;
  Transaction tx(*this, "appendUpdates");
  for (size_t i = 0; i < us.size(); ++i) {
    Query(*this, kAppendUpdate, "appendUpdates")
        .bind(1, us[i].sessionId)
        .bind(2, us[i].seq)
        .bind(3, bodies[i])
        .bind(4, us[i].receivedMs)
        .run();
    out.push_back(sqlite3_changes(db_) > 0);
  }
  tx.commit();
  return out;
}

std::vector<StoredUpdate> SqliteStore::updates(const std::string& sessionId, int64_t afterSeq) {
  std::lock_guard lock(mu_);
  std::vector<StoredUpdate> out;
  Query q(*this, kListUpdates, "updates");
  q.bind(1, sessionId).bind(2, afterSeq);
  while (q.step()) out.push_back({sessionId, q.integer(0), q.jsonColumn(1), q.integer(2)});
  return out;
}

int64_t SqliteStore::lastSeq(const std::string& sessionId) {
  std::lock_guard lock(mu_);
  Query q(*this, kLastSeq, "lastSeq");
  q.bind(1, sessionId);
  return q.step() ? q.integer(0) : 0;
}

uint64_t SqliteStore::idCeiling() {
  std::lock_guard lock(mu_);
  static const std::string key = "id_ceiling";
  Query q(*this, kGetMeta, "idCeiling");
  q.bind(1, key);
  return q.step() ? static_cast<uint64_t>(q.integer(0)) : 0;
}

void SqliteStore::raiseIdCeiling(uint64_t ceiling) {
  std::lock_guard lock(mu_);
  static const std::string key = "id_ceiling";
  Query(*this, kPutMeta, "raiseIdCeiling").bind(1, key).bind(2, static_cast<int64_t>(ceiling)).run();
}

void SqliteStore::putPlan(const StoredPlan& p) {
  std::string record = toText(p.record, "putPlan");
  std::lock_guard lock(mu_);
  Query(*this, kPutPlan, "putPlan")
      .bind(1, p.id)
      .bind(2, p.sessionId)
      .bind(3, record)
      .bind(4, p.updatedMs)
      .run();
}

std::optional<StoredPlan> SqliteStore::plan(const std::string& id) {
  std::lock_guard lock(mu_);
  Query q(*this, kGetPlan, "plan");
  q.bind(1, id);
  if (!q.step()) return std::nullopt;
  return StoredPlan{q.text(0), q.text(1), q.jsonColumn(2), q.integer(3)};
}

std::vector<StoredPlan> SqliteStore::plans(const std::string& sessionId) {
  std::lock_guard lock(mu_);
  std::vector<StoredPlan> out;
  Query q(*this, kListPlans, "plans");
  q.bind(1, sessionId);
  while (q.step()) out.push_back({q.text(0), q.text(1), q.jsonColumn(2), q.integer(3)});
  return out;
}

}  // namespace

std::unique_ptr<Store> openSqliteStore(const std::string& path) {
  return std::make_unique<SqliteStore>(path);
}

}  // namespace hatp::server
