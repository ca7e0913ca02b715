#pragma once
// Durable storage for the server: domains, sessions, the update journal and plan results.
// The interface hides the database so a server-grade one can replace SQLite later.
// Implementations are thread-safe; every call that returns has made its change durable
// against a process crash (kill -9).
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace hatp::server {

class StoreError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct StoredDomain {
  std::string id;
  std::string name;
  std::string source;  // HATP text
  int64_t createdMs = 0;
};

struct StoredSession {
  std::string id;
  std::string domainId;
  nlohmann::json spec;  // the creation request (state text, agents, beliefs, scene)
  int64_t createdMs = 0;
};

struct StoredUpdate {
  std::string sessionId;
  int64_t seq = 0;
  nlohmann::json body;
  int64_t receivedMs = 0;
};

struct StoredPlan {
  std::string id;
  std::string sessionId;  // empty for stateless plans
  nlohmann::json record;  // status, request, result
  int64_t updatedMs = 0;
};

// A session's state at one point of its journal: recovery starts from the session's newest
// snapshot and replays only the updates after `seq`, so that a restart does not grow with the
// history (issue 16, defect 12). The store keeps one snapshot per session; the service writes
// it only once every update with seq <= `seq` is in the journal.
struct StoredSnapshot {
  std::string sessionId;
  int64_t seq = 0;       // the journal up to and including this seq is in the snapshot
  nlohmann::json state;  // the service's encoding (server/src/snapshot.cpp), opaque here
  std::string geometry;  // the scene's state (octree...), opaque bytes; may be empty
  int64_t createdMs = 0;
};

class Store {
 public:
  virtual ~Store() = default;

  virtual void putDomain(const StoredDomain& d) = 0;  // insert or replace
  virtual bool deleteDomain(const std::string& id) = 0;
  virtual std::vector<StoredDomain> domains() = 0;  // in creation order

  virtual void putSession(const StoredSession& s) = 0;  // insert or replace
  // Deletes the session, its updates and its plans.
  virtual bool deleteSession(const std::string& id) = 0;
  virtual std::vector<StoredSession> sessions() = 0;  // in creation order

  // Appends to the session's journal. False if (session, seq) is already there: an update is
  // never stored twice.
  virtual bool appendUpdate(const StoredUpdate& u) = 0;
  // Group commit: appends several updates at once (SQLite: one transaction, all or none).
  // Per update, false if (session, seq) was already there.
  virtual std::vector<bool> appendUpdates(const std::vector<StoredUpdate>& us) {
    std::vector<bool> out;
    for (const auto& u : us) out.push_back(appendUpdate(u));
    return out;
  }
  // The session's updates with seq > afterSeq, in seq order.
  virtual std::vector<StoredUpdate> updates(const std::string& sessionId, int64_t afterSeq) = 0;
  // At most `limit` of them: recovery reads the journal page by page, never all of it at once.
  // (The default reads them all and keeps the first `limit`: override it.)
  virtual std::vector<StoredUpdate> updatesPage(const std::string& sessionId, int64_t afterSeq,
                                                size_t limit) {
    std::vector<StoredUpdate> all = updates(sessionId, afterSeq);
    if (all.size() > limit) all.resize(limit);
    return all;
  }
  virtual int64_t lastSeq(const std::string& sessionId) = 0;  // 0 when none

  virtual void putPlan(const StoredPlan& p) = 0;  // insert or replace
  virtual std::optional<StoredPlan> plan(const std::string& id) = 0;
  virtual std::vector<StoredPlan> plans(const std::string& sessionId) = 0;  // in creation order

  // Snapshots and retention (issue 16, defect 12). A store that does not override these keeps
  // no snapshot and deletes nothing: recovery then replays whole journals, which is correct,
  // only slow. Implement all four or none.
  //
  // Replaces the session's snapshot, atomically (a crash leaves the old one or the new one).
  // deleteSession deletes it too.
  virtual void putSnapshot(const StoredSnapshot&) {}
  // The session's snapshot, if any.
  virtual std::optional<StoredSnapshot> snapshot(const std::string& /*sessionId*/) {
    return std::nullopt;
  }
  // Deletes the session's oldest updates with seq <= uptoSeq, at most `limit` of them (the
  // caller deletes in rounds so that no write waits behind one long delete); how many it
  // deleted. lastSeq answers for what is left: the service takes a session's last seq from its
  // snapshot too, so that a seq is never reused.
  virtual size_t deleteUpdates(const std::string& /*sessionId*/, int64_t /*uptoSeq*/,
                               size_t /*limit*/) {
    return 0;
  }
  // Deletes these plan records (missing ids are skipped), in one transaction; how many existed.
  virtual size_t deletePlans(const std::vector<std::string>& /*ids*/) { return 0; }

  // Ids are never given twice, even after the newest object was deleted and the server
  // restarted: the service reserves blocks of ids by raising this ceiling (0 when never set)
  // before it hands them out. The ceiling never goes down.
  virtual uint64_t idCeiling() = 0;
  virtual void raiseIdCeiling(uint64_t ceiling) = 0;
  // Reserves `count` ids from `next` on, or later ones when another process sharing the store
  // reserved those: the first id of the block, whose end is now the ceiling. (Several nodes on
  // one PostgreSQL database; alone, this is raiseIdCeiling.)
  virtual uint64_t reserveIds(uint64_t next, uint64_t count) {
    raiseIdCeiling(next + count);
    return next;
  }
};

// The SQLite store's settings (hatpd's --sqlite-sync, --sqlite-checkpoint, --store-trace; the
// library reads no environment variables).
struct SqliteOptions {
  // PRAGMA synchronous: NORMAL (a process crash loses nothing acknowledged; a power loss may
  // lose the last half second), FULL or EXTRA (every commit fsynced). Case-insensitive.
  std::string synchronous = "NORMAL";
  // "background" (a checkpointer thread, off the request path) or "commit" (SQLite's own, in
  // the commit that crosses 1000 WAL pages; for comparisons).
  std::string checkpoint = "background";
  // Appends one line per write and per checkpoint (times, WAL pages) to this file; empty: none.
  std::string traceFile;
};

// SQLite in WAL mode at `path` (created if missing). Throws StoreError (also for options it
// does not know).
std::unique_ptr<Store> openSqliteStore(const std::string& path, const SqliteOptions& options = {});
// Nothing survives the process; for tests and `--data-dir none`.
std::unique_ptr<Store> openMemoryStore();

}  // namespace hatp::server
