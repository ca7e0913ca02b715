#pragma once
// The SQLite store's pieces shared by its two files: the class, the cached statements and
// the RAII helpers around them (sqlite_store.cpp: opening, schema, checkpoints; sqlite_records.cpp:
// the Store operations). Private to server/src.
#include <sqlite3.h>

#include <array>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <utility>

#include "hatp/server/store.hpp"

namespace hatp::server::sqlite_store {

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

inline int64_t microsSince(Clock::time_point t0) {
  return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t0).count();
}

// The cached statements (their SQL: kSql in sqlite_store.cpp).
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
  kListUpdatesPage,
  kDeleteUpdates,
  kPutSnapshot,
  kGetSnapshot,
  kDeleteSessionSnapshot,
  kDeletePlan,
  kStmtCount
};

inline std::string toText(const json& j, const char* op) {
  if (j.is_discarded()) throw StoreError(std::string(op) + ": cannot store a discarded JSON value");
  try {
    return j.dump();
  } catch (const json::exception& e) {
    throw StoreError(std::string(op) + ": cannot store JSON: " + e.what());
  }
}

inline json fromText(const std::string& text, const char* op) {
  try {
    return json::parse(text);
  } catch (const json::exception& e) {
    throw StoreError(std::string(op) + ": corrupt JSON in the database: " + e.what());
  }
}

enum class CheckpointMode { Background, Commit };

class SqliteStore final : public Store {
 public:
  SqliteStore(const std::string& path, const SqliteOptions& options);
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
  std::vector<StoredUpdate> updatesPage(const std::string& sessionId, int64_t afterSeq,
                                        size_t limit) override;
  size_t deleteUpdates(const std::string& sessionId, int64_t uptoSeq, size_t limit) override;
  void putSnapshot(const StoredSnapshot& s) override;
  std::optional<StoredSnapshot> snapshot(const std::string& sessionId) override;
  size_t deletePlans(const std::vector<std::string>& ids) override;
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

  std::FILE* trace_ = nullptr;  // SqliteOptions::traceFile
  std::mutex traceMu_;
};

// Holds the store's lock for one write; with a trace file, writes its trace line.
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
  Query& bindBlob(int i, const std::string& v) {
    check(sqlite3_bind_blob64(st_, i, v.data(), v.size(), SQLITE_STATIC));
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
  std::string blob(int col) const {
    auto* p = static_cast<const char*>(sqlite3_column_blob(st_, col));
    int n = sqlite3_column_bytes(st_, col);
    return p ? std::string(p, static_cast<size_t>(n)) : std::string();
  }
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

}  // namespace hatp::server::sqlite_store
