// SQLite implementation of Store (see store.hpp), on the SQLite C API.
//
// Durability. The database runs in WAL mode with synchronous=NORMAL. A commit has been written
// to the WAL file (so it is in the OS page cache) before the call returns, so a process crash
// (kill -9, abort, an OOM kill) loses nothing that was acknowledged: that is the guarantee the
// interface promises. A power loss or a kernel crash may lose the transactions committed since
// the last checkpoint (which fsyncs the WAL, then the database), without corrupting the
// database; the background checkpointer (below) runs at most kCheckpointDelay after a commit,
// so that window is about half a second of writes. Setting the environment variable
// HATP_SQLITE_SYNC=FULL makes every commit fsync the WAL and so survive power loss too, at the
// cost measured by server/tests/store_bench.cpp.
//
// Checkpoints. SQLite's automatic checkpoint runs inside the commit that takes the WAL past 1000
// pages and fsyncs twice: 10 to 15 ms on the request path of whichever write crossed the line
// (bench/server/README.md). The writer connection therefore has it off (wal_autocheckpoint=0)
// and a thread with its own connection runs PASSIVE checkpoints, which never block the writer:
// when a commit leaves kCheckpointPages or more in the WAL, and kCheckpointDelay after the first
// commit since the last checkpoint. A passive checkpoint cannot let the WAL start over while the
// writer keeps appending; if the WAL still holds kWalHardPages or more after one, the
// checkpointer copies the rest while holding the store's lock (writes wait for one small
// checkpoint, every few thousand pages under sustained writes), so that the next write starts
// the WAL over. Should the checkpointer still fall behind (starved, or a
// reader holding an old snapshot), a commit that leaves kWalLimitPages or more checkpoints
// itself, as SQLite would, so the WAL stays bounded at any write rate. At close the writer runs
// a TRUNCATE checkpoint. HATP_SQLITE_CHECKPOINT=commit restores SQLite's automatic checkpoint in
// the commit (for comparisons). HATP_STORE_TRACE=FILE appends one line per write (time spent
// waiting for the store, in the statement and commit, in a checkpoint run by that commit, WAL
// pages after it) and per background checkpoint to FILE.
//
// Concurrency. One writer connection, used under a mutex; every statement is prepared once and
// reused. The checkpointer's connection is only used by its thread.
//
// Order. Domains, sessions and plans carry an `ord INTEGER PRIMARY KEY` assigned on first
// insertion; listings sort by it. Replacing a record (upsert) keeps its place. An explicit
// INTEGER PRIMARY KEY is used rather than the implicit rowid because VACUUM may renumber the
// latter.
//
// Schema. `PRAGMA user_version` holds the schema version and `PRAGMA application_id` marks the
// file as a hatp store. kMigrations[v] upgrades version v to v + 1, inside the transaction that
// opens the store; a file with a newer version than this build knows is refused.
#include <spdlog/spdlog.h>
#include <sqlite3.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iterator>
#include <mutex>
#include <system_error>
#include <thread>
#include <utility>

#include "hatp/server/store.hpp"

namespace hatp::server {

namespace {

using nlohmann::json;

constexpr int kApplicationId = 0x48415450;  // "HATP"
constexpr int kBusyTimeoutMs = 5000;
constexpr const char* kJournalSizeLimit = "67108864";  // WAL truncated to 64 MiB after checkpoints
// Background checkpoints (see the top of the file).
constexpr int kCheckpointPages = 1000;  // SQLite's own auto-checkpoint threshold
constexpr int kWalHardPages = 4 * kCheckpointPages;
// Past this the writer checkpoints in its own commit: the checkpointer did not keep up (a
// starved thread, a reader holding an old snapshot). It bounds the WAL to about 32 MiB.
constexpr int kWalLimitPages = 2 * kWalHardPages;
constexpr auto kCheckpointDelay = std::chrono::milliseconds(500);

using Clock = std::chrono::steady_clock;

int64_t microsSince(Clock::time_point t0) {
  return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t0).count();
}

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

enum class CheckpointMode { Background, Commit };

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
  friend class Writing;
  void close() noexcept;
  // After each commit of the writer connection (under mu_): pages = frames now in the WAL.
  static int walHook(void* self, sqlite3* db, const char* name, int pages);
  void startCheckpointer(const std::string& sync);
  void stopCheckpointer() noexcept;
  void checkpointLoop();
  int checkpointOnce();  // the WAL frames copied into the database file (-1: none)
  void traceLine(const char* text);
  void exec(const char* sql, const char* op);
  int64_t pragmaInt(const char* name, const char* op);
  std::string pragmaText(const char* sql, const char* op);
  int64_t checkIdentity();  // the schema version; throws for foreign or newer files
  void migrate();

  std::string path_;
  sqlite3* db_ = nullptr;
  std::array<sqlite3_stmt*, kStmtCount> stmts_{};
  std::mutex mu_;
  CheckpointMode checkpointMode_ = CheckpointMode::Background;
  // Set by walHook during the current write, for the trace (under mu_).
  int64_t commitCheckpointUs_ = 0;
  int walPages_ = -1;

  // The background checkpointer: its connection, thread and what the writer tells it.
  sqlite3* ckDb_ = nullptr;
  std::thread ckThread_;
  std::mutex ckMu_;
  std::condition_variable ckCv_;
  bool ckStop_ = false;
  bool ckDirty_ = false;  // commits since the last checkpoint started
  int ckPages_ = 0;       // WAL frames after the last commit
  int ckBase_ = 0;        // of which the last checkpoint copied (0 once the WAL starts over)
  Clock::time_point ckDirtySince_;

  std::FILE* trace_ = nullptr;  // HATP_STORE_TRACE
  std::mutex traceMu_;
};

// Holds the store's lock for one write; with HATP_STORE_TRACE, writes its trace line.
class Writing {
 public:
  Writing(SqliteStore& store, const char* op, std::string detail = {})
      : store_(store), op_(op), detail_(std::move(detail)) {
    if (store_.trace_) t0_ = Clock::now();
    lock_ = std::unique_lock(store_.mu_);
    if (store_.trace_) {
      waitUs_ = microsSince(t0_);
      t0_ = Clock::now();
      store_.commitCheckpointUs_ = 0;
      store_.walPages_ = -1;
    }
  }
  ~Writing() {
    if (!store_.trace_) return;
    char line[256];
    std::snprintf(line, sizeof line,
                  "write %s %s wait_us=%lld run_us=%lld checkpoint_us=%lld wal_pages=%d", op_,
                  detail_.empty() ? "-" : detail_.c_str(), static_cast<long long>(waitUs_),
                  static_cast<long long>(microsSince(t0_)),
                  static_cast<long long>(store_.commitCheckpointUs_), store_.walPages_);
    store_.traceLine(line);
  }
  Writing(const Writing&) = delete;
  Writing& operator=(const Writing&) = delete;

 private:
  SqliteStore& store_;
  const char* op_;
  std::string detail_;
  std::unique_lock<std::mutex> lock_;  // released after the trace line
  Clock::time_point t0_;
  int64_t waitUs_ = 0;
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

CheckpointMode checkpointMode() {
  const char* env = std::getenv("HATP_SQLITE_CHECKPOINT");
  std::string mode = env ? env : "";
  if (mode.empty() || mode == "background") return CheckpointMode::Background;
  if (mode == "commit") return CheckpointMode::Commit;
  throw StoreError("openSqliteStore: HATP_SQLITE_CHECKPOINT must be background or commit, not '" +
                   mode + "'");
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
  checkpointMode_ = checkpointMode();
  if (const char* trace = std::getenv("HATP_STORE_TRACE"); trace && *trace) {
    trace_ = std::fopen(trace, "a");
    if (!trace_)
      throw StoreError(std::string("openSqliteStore: cannot open HATP_STORE_TRACE file '") + trace +
                       "'");
  }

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
    // No checkpoint inside commits: walHook replaces SQLite's automatic one.
    exec("PRAGMA wal_autocheckpoint=0", op);
    sqlite3_wal_hook(db_, &SqliteStore::walHook, this);
    if (checkpointMode_ == CheckpointMode::Background) startCheckpointer(sync);
  } catch (...) {
    close();
    throw;
  }
}

SqliteStore::~SqliteStore() {
  stopCheckpointer();
  // Clean shutdown: everything into the database file and an empty WAL. (The last connection to
  // close checkpoints and deletes the WAL anyway; this also covers other connections staying
  // open, and says so when it cannot.)
  if (db_) {
    auto t0 = Clock::now();
    int rc = sqlite3_wal_checkpoint_v2(db_, "main", SQLITE_CHECKPOINT_TRUNCATE, nullptr, nullptr);
    if (rc != SQLITE_OK && rc != SQLITE_BUSY)
      spdlog::warn("sqlite store {}: checkpoint at close: {}", path_, sqlite3_errmsg(db_));
    if (trace_) {
      char line[128];
      std::snprintf(line, sizeof line, "checkpoint truncate us=%lld rc=%d",
                    static_cast<long long>(microsSince(t0)), rc);
      traceLine(line);
    }
  }
  close();
}

void SqliteStore::close() noexcept {
  stopCheckpointer();
  for (auto*& st : stmts_) {
    sqlite3_finalize(st);
    st = nullptr;
  }
  if (db_) sqlite3_close_v2(db_);
  db_ = nullptr;
  if (trace_) std::fclose(trace_);
  trace_ = nullptr;
}

void SqliteStore::traceLine(const char* text) {
  auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                std::chrono::system_clock::now().time_since_epoch())
                .count();
  std::lock_guard lock(traceMu_);
  std::fprintf(trace_, "%lld %s\n", static_cast<long long>(ms), text);
}

int SqliteStore::walHook(void* arg, sqlite3* db, const char* name, int pages) {
  auto* self = static_cast<SqliteStore*>(arg);
  self->walPages_ = pages;
  if (self->checkpointMode_ == CheckpointMode::Commit) {
    // What SQLite's automatic checkpoint does (sqlite3WalDefaultHook), timed.
    if (pages >= kCheckpointPages) {
      auto t0 = Clock::now();
      sqlite3_wal_checkpoint(db, name);
      self->commitCheckpointUs_ += microsSince(t0);
    }
    return SQLITE_OK;
  }
  if (pages >= kWalLimitPages) {
    auto t0 = Clock::now();
    sqlite3_wal_checkpoint_v2(db, name, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
    self->commitCheckpointUs_ += microsSince(t0);
  }
  bool wake = false;
  {
    std::lock_guard lock(self->ckMu_);
    self->ckPages_ = pages;
    if (pages < self->ckBase_) self->ckBase_ = 0;  // the WAL started over
    if (!self->ckDirty_) {
      self->ckDirty_ = true;
      self->ckDirtySince_ = Clock::now();
      wake = true;
    } else if (pages - self->ckBase_ >= kCheckpointPages) {
      wake = true;
    }
  }
  if (wake) self->ckCv_.notify_one();
  return SQLITE_OK;
}

void SqliteStore::startCheckpointer(const std::string& sync) {
  const char* op = "openSqliteStore (checkpointer)";
  int rc =
      sqlite3_open_v2(path_.c_str(), &ckDb_,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX | SQLITE_OPEN_EXRESCODE, nullptr);
  if (rc != SQLITE_OK) {
    std::string msg = ckDb_ ? sqlite3_errmsg(ckDb_) : sqlite3_errstr(rc);
    sqlite3_close_v2(ckDb_);
    ckDb_ = nullptr;
    throw StoreError(std::string(op) + ": " + msg + " (sqlite code " + std::to_string(rc) +
                     ", database " + path_ + ")");
  }
  sqlite3_busy_timeout(ckDb_, kBusyTimeoutMs);
  // A checkpoint syncs the WAL and the database as this connection's setting says.
  rc = sqlite3_exec(ckDb_, ("PRAGMA synchronous=" + sync).c_str(), nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) {
    std::string msg = sqlite3_errmsg(ckDb_);
    sqlite3_close_v2(ckDb_);
    ckDb_ = nullptr;
    throw StoreError(std::string(op) + ": " + msg + " (database " + path_ + ")");
  }
  ckThread_ = std::thread([this] { checkpointLoop(); });
}

void SqliteStore::stopCheckpointer() noexcept {
  if (ckThread_.joinable()) {
    {
      std::lock_guard lock(ckMu_);
      ckStop_ = true;
    }
    ckCv_.notify_one();
    ckThread_.join();
  }
  if (ckDb_) sqlite3_close_v2(ckDb_);
  ckDb_ = nullptr;
}

// Checkpoints once the WAL holds kCheckpointPages more than the last checkpoint copied, or
// kCheckpointDelay after the first commit since the last checkpoint. (The WAL starts over only
// when a write begins after a checkpoint copied all of it; until then its size stays, and
// checkpointing again at every commit would only chase the writer with fsyncs.)
void SqliteStore::checkpointLoop() {
  std::unique_lock lock(ckMu_);
  for (;;) {
    ckCv_.wait(lock, [&] { return ckStop_ || ckDirty_; });
    if (ckStop_) return;
    ckCv_.wait_until(lock, ckDirtySince_ + kCheckpointDelay,
                     [&] { return ckStop_ || ckPages_ - ckBase_ >= kCheckpointPages; });
    if (ckStop_) return;
    ckDirty_ = false;
    lock.unlock();
    int copied = checkpointOnce();
    lock.lock();
    if (copied > 0 && ckPages_ >= copied) ckBase_ = copied;
  }
}

int SqliteStore::checkpointOnce() {
  auto run = [&](int mode, const char* name) {
    int log = -1, copied = -1;
    auto t0 = Clock::now();
    int rc = sqlite3_wal_checkpoint_v2(ckDb_, "main", mode, &log, &copied);
    if (trace_) {
      char line[160];
      std::snprintf(line, sizeof line, "checkpoint %s us=%lld wal_pages=%d copied=%d rc=%d", name,
                    static_cast<long long>(microsSince(t0)), log, copied, rc);
      traceLine(line);
    }
    // BUSY: another connection is checkpointing, or (RESTART) the writers did not pause in
    // time; the next round tries again.
    if (rc != SQLITE_OK && rc != SQLITE_BUSY)
      spdlog::warn("sqlite store {}: {} checkpoint: {} (sqlite code {})", path_, name,
                   sqlite3_errmsg(ckDb_), rc);
    if (rc != SQLITE_OK) log = copied = -1;
    return std::pair(log, copied);
  };
  auto [log, copied] = run(SQLITE_CHECKPOINT_PASSIVE, "passive");
  // Commits during each checkpoint kept the WAL from starting over. Copy the rest while writes
  // wait on the store's lock (a mutex, not SQLite's busy handler, which sleeps in steps of up
  // to 100 ms): that catch-up has only the frames since the passive checkpoint, and the next
  // write starts the WAL over.
  if (log >= kWalHardPages) {
    std::lock_guard lock(mu_);
    copied = run(SQLITE_CHECKPOINT_PASSIVE, "catch-up").second;
  }
  return copied;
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
  Writing w(*this, "putDomain");
  Query(*this, kPutDomain, "putDomain")
      .bind(1, d.id)
      .bind(2, d.name)
      .bind(3, d.source)
      .bind(4, d.createdMs)
      .run();
}

bool SqliteStore::deleteDomain(const std::string& id) {
  Writing w(*this, "deleteDomain");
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
  Writing w(*this, "putSession");
  Query(*this, kPutSession, "putSession")
      .bind(1, s.id)
      .bind(2, s.domainId)
      .bind(3, spec)
      .bind(4, s.createdMs)
      .run();
}

bool SqliteStore::deleteSession(const std::string& id) {
  const char* op = "deleteSession";
  Writing w(*this, op);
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
  Writing w(*this, "appendUpdate");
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
  Writing w(*this, "appendUpdates", std::to_string(us.size()));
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
  Writing w(*this, "raiseIdCeiling");
  static const std::string key = "id_ceiling";
  Query(*this, kPutMeta, "raiseIdCeiling")
      .bind(1, key)
      .bind(2, static_cast<int64_t>(ceiling))
      .run();
}

void SqliteStore::putPlan(const StoredPlan& p) {
  std::string record = toText(p.record, "putPlan");
  std::string status;  // for the trace
  if (trace_ && p.record.is_object())
    if (auto it = p.record.find("status"); it != p.record.end() && it->is_string())
      status = it->get<std::string>();
  Writing w(*this, "putPlan", std::move(status));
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
