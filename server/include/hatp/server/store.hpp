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
  virtual int64_t lastSeq(const std::string& sessionId) = 0;  // 0 when none

  virtual void putPlan(const StoredPlan& p) = 0;  // insert or replace
  virtual std::optional<StoredPlan> plan(const std::string& id) = 0;
  virtual std::vector<StoredPlan> plans(const std::string& sessionId) = 0;  // in creation order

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

// SQLite in WAL mode at `path` (created if missing). Throws StoreError.
std::unique_ptr<Store> openSqliteStore(const std::string& path);
// Nothing survives the process; for tests and `--data-dir none`.
std::unique_ptr<Store> openMemoryStore();

}  // namespace hatp::server
