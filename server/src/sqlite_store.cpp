// SQLite implementation of Store (see store.hpp), on the SQLite C API.
//
// Durability. The database runs in WAL mode with synchronous=NORMAL. A commit has been written
// to the WAL file (so it is in the OS page cache) before the call returns, so a process crash
// (kill -9, abort, an OOM kill) loses nothing that was acknowledged: that is the guarantee the
// interface promises. A power loss or a kernel crash may lose the transactions committed since
// the last checkpoint (which fsyncs the WAL, then the database), without corrupting the
// database; the background checkpointer (below) runs at most kCheckpointDelay after a commit,
// so that window is about half a second of writes. SqliteOptions::synchronous "FULL" (hatpd
// --sqlite-sync FULL) makes every commit fsync the WAL and so survive power loss too, at the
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
// a TRUNCATE checkpoint. SqliteOptions::checkpoint "commit" (hatpd --sqlite-checkpoint commit)
// restores SQLite's automatic checkpoint in the commit (for comparisons). A trace file
// (SqliteOptions::traceFile, hatpd --store-trace FILE) gets one line per write (time spent
// waiting for the store, in the statement and commit, in a checkpoint run by that commit, WAL
// pages after it) and per background checkpoint.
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
#include "sqlite_store.hpp"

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

namespace hatp::server {

namespace sqlite_store {
namespace {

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
    // 2 -> 3: one snapshot per session (recovery replays only the journal after it).
    R"sql(
CREATE TABLE snapshots(
  session_id TEXT PRIMARY KEY,
  seq INTEGER NOT NULL,
  state TEXT NOT NULL,
  geometry BLOB NOT NULL,
  created_ms INTEGER NOT NULL
);
)sql",
};
constexpr int kSchemaVersion = static_cast<int>(std::size(kMigrations));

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
    "SELECT seq, body, received_ms FROM updates WHERE session_id = ?1 AND seq > ?2 ORDER BY seq "
    "LIMIT ?3",
    "DELETE FROM updates WHERE session_id = ?1 AND seq IN (SELECT seq FROM updates WHERE "
    "session_id = ?1 AND seq <= ?2 ORDER BY seq LIMIT ?3)",
    "INSERT INTO snapshots(session_id, seq, state, geometry, created_ms) VALUES(?1, ?2, ?3, ?4, "
    "?5) ON CONFLICT(session_id) DO UPDATE SET seq = excluded.seq, state = excluded.state, "
    "geometry = excluded.geometry, created_ms = excluded.created_ms",
    "SELECT seq, state, geometry, created_ms FROM snapshots WHERE session_id = ?1",
    "DELETE FROM snapshots WHERE session_id = ?1",
    "DELETE FROM plans WHERE id = ?1",
};
static_assert(std::size(kSql) == kStmtCount);

}  // namespace

std::string synchronousMode(const SqliteOptions& options) {
  std::string mode = options.synchronous.empty() ? "NORMAL" : options.synchronous;
  std::transform(mode.begin(), mode.end(), mode.begin(),
                 [](unsigned char c) { return static_cast<char>(std::toupper(c)); });
  if (mode != "NORMAL" && mode != "FULL" && mode != "EXTRA")
    throw StoreError("openSqliteStore: synchronous must be NORMAL, FULL or EXTRA, not '" +
                     options.synchronous + "'");
  return mode;
}

CheckpointMode checkpointMode(const SqliteOptions& options) {
  const std::string& mode = options.checkpoint;
  if (mode.empty() || mode == "background") return CheckpointMode::Background;
  if (mode == "commit") return CheckpointMode::Commit;
  throw StoreError("openSqliteStore: checkpoint must be background or commit, not '" + mode + "'");
}

SqliteStore::SqliteStore(const std::string& path, const SqliteOptions& options) : path_(path) {
  const char* op = "openSqliteStore";
  if (path.empty()) throw StoreError("openSqliteStore: empty database path");
  // SQLite creates the file but never its directory; say so plainly rather than "unable to open
  // database file".
  std::filesystem::path dir = std::filesystem::path(path).parent_path();
  std::error_code ec;
  if (!dir.empty() && !std::filesystem::is_directory(dir, ec))
    throw StoreError("openSqliteStore: directory '" + dir.string() + "' of database '" + path +
                     "' does not exist");
  std::string sync = synchronousMode(options);
  checkpointMode_ = checkpointMode(options);
  if (!options.traceFile.empty()) {
    trace_ = std::fopen(options.traceFile.c_str(), "a");
    if (!trace_)
      throw StoreError("openSqliteStore: cannot open the trace file '" + options.traceFile + "'");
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

}  // namespace sqlite_store

std::unique_ptr<Store> openSqliteStore(const std::string& path, const SqliteOptions& options) {
  return std::make_unique<sqlite_store::SqliteStore>(path, options);
}

}  // namespace hatp::server
