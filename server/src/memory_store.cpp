// In-memory implementation of Store, with the semantics of the SQLite one: creation order kept
// (a replaced record keeps its place), duplicate (session, seq) refused, deleteSession removes
// its updates, plans and snapshot. JSON goes through the same text round trip as in SQLite (dump,
// then parse), so values that SQLite would not store (invalid UTF-8) are refused here too and
// values that SQLite would change (NaN becomes null) change the same way.
#include <cstdint>
#include <map>
#include <mutex>
#include <unordered_map>

#include "hatp/server/store.hpp"

namespace hatp::server {

namespace {

using nlohmann::json;

json normalised(const json& j, const char* op) {
  if (j.is_discarded()) throw StoreError(std::string(op) + ": cannot store a discarded JSON value");
  try {
    return json::parse(j.dump());
  } catch (const json::exception& e) {
    throw StoreError(std::string(op) + ": cannot store JSON: " + e.what());
  }
}

// Records keyed by id, listed in order of first insertion.
template <typename T>
class OrderedTable {
 public:
  void put(const std::string& id, T value) {
    auto [it, inserted] = ordOf_.try_emplace(id, next_);
    if (inserted) ++next_;
    rows_[it->second] = std::move(value);
  }
  bool erase(const std::string& id) {
    auto it = ordOf_.find(id);
    if (it == ordOf_.end()) return false;
    rows_.erase(it->second);
    ordOf_.erase(it);
    return true;
  }
  const T* find(const std::string& id) const {
    auto it = ordOf_.find(id);
    return it == ordOf_.end() ? nullptr : &rows_.at(it->second);
  }
  const std::map<int64_t, T>& rows() const { return rows_; }

 private:
  std::unordered_map<std::string, int64_t> ordOf_;
  std::map<int64_t, T> rows_;
  int64_t next_ = 1;
};

class MemoryStore final : public Store {
 public:
  void putDomain(const StoredDomain& d) override {
    std::lock_guard lock(mu_);
    domains_.put(d.id, d);
  }
  bool deleteDomain(const std::string& id) override {
    std::lock_guard lock(mu_);
    return domains_.erase(id);
  }
  std::vector<StoredDomain> domains() override {
    std::lock_guard lock(mu_);
    return values(domains_);
  }

  void putSession(const StoredSession& s) override {
    StoredSession copy{s.id, s.domainId, normalised(s.spec, "putSession"), s.createdMs};
    std::lock_guard lock(mu_);
    sessions_.put(s.id, std::move(copy));
  }
  bool deleteSession(const std::string& id) override {
    std::lock_guard lock(mu_);
    updates_.erase(id);
    snapshots_.erase(id);
    std::vector<std::string> planIds;
    for (const auto& [ord, p] : plans_.rows())
      if (p.sessionId == id) planIds.push_back(p.id);
    for (const auto& planId : planIds) plans_.erase(planId);
    return sessions_.erase(id);
  }
  std::vector<StoredSession> sessions() override {
    std::lock_guard lock(mu_);
    return values(sessions_);
  }

  bool appendUpdate(const StoredUpdate& u) override {
    StoredUpdate copy{u.sessionId, u.seq, normalised(u.body, "appendUpdate"), u.receivedMs};
    std::lock_guard lock(mu_);
    return updates_[u.sessionId].try_emplace(u.seq, std::move(copy)).second;
  }
  std::vector<StoredUpdate> updates(const std::string& sessionId, int64_t afterSeq) override {
    std::lock_guard lock(mu_);
    std::vector<StoredUpdate> out;
    auto it = updates_.find(sessionId);
    if (it == updates_.end()) return out;
    for (auto u = it->second.upper_bound(afterSeq); u != it->second.end(); ++u)
      out.push_back(u->second);
    return out;
  }
  std::vector<StoredUpdate> updatesPage(const std::string& sessionId, int64_t afterSeq,
                                        size_t limit) override {
    std::lock_guard lock(mu_);
    std::vector<StoredUpdate> out;
    auto it = updates_.find(sessionId);
    if (it == updates_.end()) return out;
    for (auto u = it->second.upper_bound(afterSeq); u != it->second.end() && out.size() < limit;
         ++u)
      out.push_back(u->second);
    return out;
  }
  size_t deleteUpdates(const std::string& sessionId, int64_t uptoSeq, size_t limit) override {
    std::lock_guard lock(mu_);
    auto it = updates_.find(sessionId);
    if (it == updates_.end()) return 0;
    auto& journal = it->second;
    size_t n = 0;
    while (n < limit && !journal.empty() && journal.begin()->first <= uptoSeq) {
      journal.erase(journal.begin());
      ++n;
    }
    return n;
  }

  void putSnapshot(const StoredSnapshot& s) override {
    StoredSnapshot copy{s.sessionId, s.seq, normalised(s.state, "putSnapshot"), s.geometry,
                        s.createdMs};
    std::lock_guard lock(mu_);
    snapshots_[s.sessionId] = std::move(copy);
  }
  std::optional<StoredSnapshot> snapshot(const std::string& sessionId) override {
    std::lock_guard lock(mu_);
    auto it = snapshots_.find(sessionId);
    if (it == snapshots_.end()) return std::nullopt;
    return it->second;
  }

  int64_t lastSeq(const std::string& sessionId) override {
    std::lock_guard lock(mu_);
    auto it = updates_.find(sessionId);
    return it == updates_.end() || it->second.empty() ? 0 : it->second.rbegin()->first;
  }

  uint64_t idCeiling() override {
    std::lock_guard lock(mu_);
    return idCeiling_;
  }
  void raiseIdCeiling(uint64_t ceiling) override {
    std::lock_guard lock(mu_);
    idCeiling_ = std::max(idCeiling_, ceiling);
  }

  void putPlan(const StoredPlan& p) override {
    StoredPlan copy{p.id, p.sessionId, normalised(p.record, "putPlan"), p.updatedMs};
    std::lock_guard lock(mu_);
    plans_.put(p.id, std::move(copy));
  }
  size_t deletePlans(const std::vector<std::string>& ids) override {
    std::lock_guard lock(mu_);
    size_t n = 0;
    for (const auto& id : ids) n += plans_.erase(id);
    return n;
  }
  std::optional<StoredPlan> plan(const std::string& id) override {
    std::lock_guard lock(mu_);
    const StoredPlan* p = plans_.find(id);
    if (!p) return std::nullopt;
    return *p;
  }
  std::vector<StoredPlan> plans(const std::string& sessionId) override {
    std::lock_guard lock(mu_);
    std::vector<StoredPlan> out;
    for (const auto& [ord, p] : plans_.rows())
      if (p.sessionId == sessionId) out.push_back(p);
    return out;
  }

 private:
  template <typename T>
  static std::vector<T> values(const OrderedTable<T>& table) {
    std::vector<T> out;
    out.reserve(table.rows().size());
    for (const auto& [ord, v] : table.rows()) out.push_back(v);
    return out;
  }

  std::mutex mu_;
  OrderedTable<StoredDomain> domains_;
  OrderedTable<StoredSession> sessions_;
  std::unordered_map<std::string, std::map<int64_t, StoredUpdate>> updates_;
  std::unordered_map<std::string, StoredSnapshot> snapshots_;
  uint64_t idCeiling_ = 0;
  OrderedTable<StoredPlan> plans_;
};

}  // namespace

std::unique_ptr<Store> openMemoryStore() {
  return std::make_unique<MemoryStore>();
}

}  // namespace hatp::server
