// The Store operations of the SQLite store (sqlite_store.cpp: opening, schema, checkpoints).
#include <algorithm>
#include <string>
#include <vector>

#include "sqlite_store.hpp"

namespace hatp::server::sqlite_store {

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
  Query(*this, kDeleteSessionSnapshot, op).bind(1, id).run();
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

std::vector<StoredUpdate> SqliteStore::updatesPage(const std::string& sessionId, int64_t afterSeq,
                                                   size_t limit) {
  std::lock_guard lock(mu_);
  std::vector<StoredUpdate> out;
  out.reserve(std::min<size_t>(limit, 4096));
  Query q(*this, kListUpdatesPage, "updatesPage");
  q.bind(1, sessionId).bind(2, afterSeq).bind(3, static_cast<int64_t>(limit));
  while (q.step()) out.push_back({sessionId, q.integer(0), q.jsonColumn(1), q.integer(2)});
  return out;
}

size_t SqliteStore::deleteUpdates(const std::string& sessionId, int64_t uptoSeq, size_t limit) {
  Writing w(*this, "deleteUpdates", std::to_string(limit));
  Query(*this, kDeleteUpdates, "deleteUpdates")
      .bind(1, sessionId)
      .bind(2, uptoSeq)
      .bind(3, static_cast<int64_t>(limit))
      .run();
  return static_cast<size_t>(sqlite3_changes(db_));
}

void SqliteStore::putSnapshot(const StoredSnapshot& s) {
  std::string state = toText(s.state, "putSnapshot");
  Writing w(*this, "putSnapshot", std::to_string(state.size() + s.geometry.size()));
  Query(*this, kPutSnapshot, "putSnapshot")
      .bind(1, s.sessionId)
      .bind(2, s.seq)
      .bind(3, state)
      .bindBlob(4, s.geometry)
      .bind(5, s.createdMs)
      .run();
}

std::optional<StoredSnapshot> SqliteStore::snapshot(const std::string& sessionId) {
  std::lock_guard lock(mu_);
  Query q(*this, kGetSnapshot, "snapshot");
  q.bind(1, sessionId);
  if (!q.step()) return std::nullopt;
  return StoredSnapshot{sessionId, q.integer(0), q.jsonColumn(1), q.blob(2), q.integer(3)};
}

size_t SqliteStore::deletePlans(const std::vector<std::string>& ids) {
  const char* op = "deletePlans";
  Writing w(*this, op, std::to_string(ids.size()));
  Transaction tx(*this, op);
  size_t n = 0;
  for (const auto& id : ids) {
    Query(*this, kDeletePlan, op).bind(1, id).run();
    n += static_cast<size_t>(sqlite3_changes(db_));
  }
  tx.commit();
  return n;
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

}  // namespace hatp::server::sqlite_store
