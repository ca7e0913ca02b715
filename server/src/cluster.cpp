// Nodes and session leases in PostgreSQL (cluster.hpp).
#include "hatp/server/cluster.hpp"

#include <spdlog/spdlog.h>

#include "pg_connection.hpp"

namespace hatp::server {

namespace {

using nlohmann::json;

// Every time is the database's (clock_timestamp(), not now(): now() is the transaction's start).
const std::vector<pg::Statement> kStatements = {
    {"register_node",
     "INSERT INTO nodes(node_id, advertise, started_at, heartbeat_at) "
     "VALUES($1, $2, clock_timestamp(), clock_timestamp()) ON CONFLICT(node_id) DO UPDATE SET "
     "advertise = excluded.advertise, started_at = excluded.started_at, "
     "heartbeat_at = excluded.heartbeat_at"},
    {"node_heartbeat", "UPDATE nodes SET heartbeat_at = clock_timestamp() WHERE node_id = $1"},
    {"renew_leases",
     "UPDATE leases SET expires_at = clock_timestamp() + $2::bigint * interval '1 millisecond' "
     "WHERE node_id = $1 RETURNING session_id, epoch"},
    // Free, expired, or this node's: taken (a new epoch unless it is this node's and live).
    {"acquire_lease",
     "INSERT INTO leases(session_id, node_id, epoch, acquired_at, expires_at) "
     "VALUES($1, $2, 1, clock_timestamp(), clock_timestamp() + $3::bigint * interval '1 "
     "millisecond') ON CONFLICT(session_id) DO UPDATE SET node_id = excluded.node_id, "
     "epoch = CASE WHEN leases.node_id = excluded.node_id AND leases.expires_at > "
     "clock_timestamp() THEN leases.epoch ELSE leases.epoch + 1 END, "
     "acquired_at = CASE WHEN leases.node_id = excluded.node_id AND leases.expires_at > "
     "clock_timestamp() THEN leases.acquired_at ELSE excluded.acquired_at END, "
     "expires_at = excluded.expires_at "
     "WHERE leases.expires_at <= clock_timestamp() OR leases.node_id = excluded.node_id "
     "RETURNING epoch"},
    {"release_lease", "DELETE FROM leases WHERE session_id = $1 AND node_id = $2"},
    {"release_all", "DELETE FROM leases WHERE node_id = $1"},
    {"session_exists", "SELECT 1 FROM sessions WHERE id = $1"},
    {"owner_of",
     "SELECT l.node_id, coalesce(n.advertise, ''), l.expires_at > clock_timestamp() "
     "FROM leases l LEFT JOIN nodes n ON n.node_id = l.node_id WHERE l.session_id = $1"},
    {"orphans",
     "SELECT s.id FROM sessions s LEFT JOIN leases l ON l.session_id = s.id "
     "WHERE l.session_id IS NULL OR l.expires_at <= clock_timestamp() ORDER BY s.ord LIMIT 256"},
    // Live nodes' lease counts (the least loaded takes orphans first).
    {"loads",
     "SELECT n.node_id, (SELECT count(*) FROM leases l WHERE l.node_id = n.node_id AND "
     "l.expires_at > clock_timestamp()) FROM nodes n "
     "WHERE n.heartbeat_at > clock_timestamp() - $1::bigint * interval '1 millisecond'"},
    {"list_nodes",
     "SELECT node_id, advertise, (extract(epoch FROM started_at) * 1000)::bigint, "
     "(extract(epoch FROM heartbeat_at) * 1000)::bigint, "
     "heartbeat_at > clock_timestamp() - $1::bigint * interval '1 millisecond', "
     "(SELECT count(*) FROM leases l WHERE l.node_id = nodes.node_id AND "
     "l.expires_at > clock_timestamp()) FROM nodes ORDER BY node_id"},
    {"list_leases",
     "SELECT session_id, node_id, epoch, (extract(epoch FROM expires_at) * 1000)::bigint, "
     "expires_at > clock_timestamp() FROM leases ORDER BY session_id"},
};

bool isTrue(const pg::Result& r, int row, int col) {
  return r.text(row, col) == "t";
}

}  // namespace

Cluster::Cluster(const std::string& conninfo, ClusterConfig config) : config_(std::move(config)) {
  if (config_.nodeId.empty()) throw StoreError("cluster: the node id is empty");
  if (config_.leaseMs < 300) throw StoreError("cluster: the lease time must be 300 ms or more");
  // Two connections: the heartbeat's and the requests' checks never wait for each other long.
  pool_ = std::make_unique<pg::Pool>(conninfo, kStatements, 2);
  pool_->borrow();  // fail now if the schema lacks the tables
}

Cluster::~Cluster() {
  stop();
}

void Cluster::start(std::function<void(const std::string&)> adopt) {
  adopt_ = std::move(adopt);
  pool_->borrow()->run("cluster: register", "register_node", {config_.nodeId, config_.advertise});
  heartbeat();
  spdlog::info("cluster: node {} at {} (lease {} ms), {} sessions owned", config_.nodeId,
               config_.advertise, config_.leaseMs, owned().size());
  thread_ = std::thread([this] { loop(); });
}

void Cluster::stop() {
  {
    std::lock_guard lock(loopMu_);
    if (stopping_) return;
    stopping_ = true;
  }
  loopCv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void Cluster::releaseAll() {
  {
    std::lock_guard lock(mu_);
    leases_.clear();
    trustedUntil_ = {};
  }
  try {
    pool_->borrow()->run("cluster: release", "release_all", {config_.nodeId});
  } catch (const StoreError& e) {
    spdlog::warn("cluster: releasing the leases at shutdown: {}", e.what());
  }
}

void Cluster::loop() {
  auto period = std::chrono::milliseconds(config_.leaseMs / 3);
  std::unique_lock lock(loopMu_);
  while (!loopCv_.wait_for(lock, period, [&] { return stopping_; })) {
    lock.unlock();
    heartbeat();
    lock.lock();
  }
}

bool Cluster::trusted(Clock::time_point now) const {
  return now < trustedUntil_;
}

bool Cluster::heartbeat() {
  const std::string lease = std::to_string(config_.leaseMs);
  auto start = Clock::now();
  std::set<std::string> known;  // leases taken while the renewal runs are kept as they are
  {
    std::lock_guard lock(mu_);
    for (const auto& [session, epoch] : leases_) known.insert(session);
  }
  try {
    auto c = pool_->borrow();
    c->run("cluster: heartbeat", "node_heartbeat", {config_.nodeId});
    pg::Result r = c->run("cluster: renew", "renew_leases", {config_.nodeId, lease});
    std::map<std::string, int64_t> renewed;
    for (int i = 0; i < r.rows(); ++i) renewed[r.text(i, 0)] = r.integer(i, 1);
    std::lock_guard lock(mu_);
    for (const auto& [session, epoch] : leases_) {
      if (!known.count(session))
        renewed.emplace(session, epoch);
      else if (!renewed.count(session))
        spdlog::warn("cluster: lease of session {} lost", session);
    }
    leases_ = std::move(renewed);
    // The database's lease ends at least leaseMs after this renewal started; stop trusting ours
    // a quarter earlier (two missed heartbeats).
    trustedUntil_ = start + std::chrono::milliseconds(config_.leaseMs * 3 / 4);
    if (!dbError_.empty()) spdlog::info("cluster: database reachable again");
    dbError_.clear();
    ++heartbeats_;
  } catch (const StoreError& e) {
    std::lock_guard lock(mu_);
    if (dbError_.empty()) spdlog::error("cluster: heartbeat failed: {}", e.what());
    dbError_ = e.what();
    return false;
  }
  try {
    takeOver();
  } catch (const StoreError& e) {
    spdlog::warn("cluster: taking over sessions: {}", e.what());
  }
  return true;
}

// Expired or unleased sessions, taken while this node has at most one lease more than the
// least loaded live node, so that the survivors of a failure share the dead node's sessions.
void Cluster::takeOver() {
  {
    std::lock_guard lock(mu_);
    if (!trusted(Clock::now())) return;
  }
  std::vector<std::string> orphans;
  int64_t mine = 0, least = -1;
  {
    auto c = pool_->borrow();
    pg::Result r = c->run("cluster: orphans", "orphans");
    for (int i = 0; i < r.rows(); ++i) orphans.push_back(r.text(i, 0));
    if (orphans.empty()) return;
    pg::Result loads = c->run("cluster: loads", "loads", {std::to_string(config_.leaseMs)});
    for (int i = 0; i < loads.rows(); ++i) {
      int64_t n = loads.integer(i, 1);
      if (loads.text(i, 0) == config_.nodeId) mine = n;
      least = least < 0 ? n : std::min(least, n);
    }
  }
  for (const auto& session : orphans) {
    if (least >= 0 && mine > least + 1) break;
    if (take(session, "expired or unleased")) ++mine;
  }
}

int64_t Cluster::acquire(const std::string& sessionId) {
  const std::string lease = std::to_string(config_.leaseMs);
  pg::Result r =
      pool_->borrow()->run("cluster: acquire", "acquire_lease", {sessionId, config_.nodeId, lease});
  return r.rows() == 0 ? 0 : r.integer(0, 0);
}

// One take at a time (a request and the heartbeat may want the same session). The session
// counts as owned only once it is reloaded: no request is served from a stale copy meanwhile.
bool Cluster::take(const std::string& sessionId, const char* why) {
  std::lock_guard taking(takeMu_);
  int64_t before = 0;
  {
    std::lock_guard lock(mu_);
    if (trusted(Clock::now()) && leases_.count(sessionId)) return true;
    if (auto it = leases_.find(sessionId); it != leases_.end()) before = it->second;
    adopting_.insert(sessionId);
  }
  int64_t epoch = 0;
  try {
    epoch = acquire(sessionId);
    if (epoch != 0 && epoch != before) {
      spdlog::info("cluster: took over session {} (epoch {}, {})", sessionId, epoch, why);
      if (adopt_) adopt_(sessionId);
    }
  } catch (...) {
    std::lock_guard lock(mu_);
    adopting_.erase(sessionId);
    throw;
  }
  std::lock_guard lock(mu_);
  adopting_.erase(sessionId);
  if (epoch == 0) return false;  // another node was first
  leases_[sessionId] = epoch;
  return true;
}

bool Cluster::owns(const std::string& sessionId) {
  std::lock_guard lock(mu_);
  return trusted(Clock::now()) && leases_.count(sessionId) > 0 && !adopting_.count(sessionId);
}

std::set<std::string> Cluster::owned() {
  std::lock_guard lock(mu_);
  std::set<std::string> out;
  for (const auto& [session, epoch] : leases_) out.insert(session);
  return out;
}

std::optional<std::string> Cluster::servedElsewhere(const std::string& sessionId) {
  if (owns(sessionId)) return std::nullopt;
  try {
    {
      std::lock_guard lock(mu_);
      if (!trusted(Clock::now())) return std::string();  // cut off: serve nothing
    }
    auto c = pool_->borrow();
    pg::Result owner = c->run("cluster: owner", "owner_of", {sessionId});
    if (owner.rows() == 1 && isTrue(owner, 0, 2) && owner.text(0, 0) != config_.nodeId) {
      std::string advertise = owner.text(0, 1);
      return advertise.empty() ? std::string() : "http://" + advertise;
    }
    // No live owner (or this node's lease in the database, not known here): take it, unless
    // there is no such session (the route answers 404 then).
    if (c->run("cluster: session", "session_exists", {sessionId}).rows() == 0) return std::nullopt;
  } catch (const StoreError& e) {
    spdlog::warn("cluster: owner of {}: {}", sessionId, e.what());
    return std::string();
  }
  bool taken;
  try {
    taken = take(sessionId, "on a request");
  } catch (const StoreError& e) {
    spdlog::warn("cluster: taking session {}: {}", sessionId, e.what());
    return std::string();
  }
  if (!taken) return servedElsewhere(sessionId);  // another node was first: its address
  return std::nullopt;
}

void Cluster::created(const std::string& sessionId) {
  try {
    int64_t epoch = acquire(sessionId);
    if (epoch == 0) {
      spdlog::error("cluster: a new session {} is leased by another node", sessionId);
      return;
    }
    std::lock_guard lock(mu_);
    leases_[sessionId] = epoch;
  } catch (const StoreError& e) {
    // The heartbeat's take-over gives it an owner later.
    spdlog::warn("cluster: leasing new session {}: {}", sessionId, e.what());
  }
}

void Cluster::deleted(const std::string& sessionId) {
  {
    std::lock_guard lock(mu_);
    leases_.erase(sessionId);
  }
  try {
    pool_->borrow()->run("cluster: release", "release_lease", {sessionId, config_.nodeId});
  } catch (const StoreError& e) {
    spdlog::warn("cluster: releasing session {}: {}", sessionId, e.what());
  }
}

json Cluster::health() {
  std::lock_guard lock(mu_);
  json sessions = json::array();
  for (const auto& [session, epoch] : leases_) sessions.push_back(session);
  bool live = trusted(Clock::now());
  return {{"node_id", config_.nodeId},
          {"advertise", config_.advertise},
          {"lease_ms", config_.leaseMs},
          {"owned_sessions", live ? sessions : json::array()},
          {"database", dbError_.empty() ? json{{"state", "ok"}}
                                        : json{{"state", "unreachable"}, {"error", dbError_}}},
          {"leases_trusted", live}};
}

json Cluster::describe() {
  const std::string lease = std::to_string(config_.leaseMs);
  auto c = pool_->borrow();
  pg::Result nodes = c->run("cluster: nodes", "list_nodes", {lease});
  pg::Result leases = c->run("cluster: leases", "list_leases");
  json out = {{"node_id", config_.nodeId}, {"lease_ms", config_.leaseMs}};
  out["nodes"] = json::array();
  for (int i = 0; i < nodes.rows(); ++i)
    out["nodes"].push_back({{"node_id", nodes.text(i, 0)},
                            {"advertise", nodes.text(i, 1)},
                            {"started_ms", nodes.integer(i, 2)},
                            {"heartbeat_ms", nodes.integer(i, 3)},
                            {"alive", isTrue(nodes, i, 4)},
                            {"leases", nodes.integer(i, 5)}});
  out["leases"] = json::array();
  for (int i = 0; i < leases.rows(); ++i)
    out["leases"].push_back({{"session", leases.text(i, 0)},
                             {"node_id", leases.text(i, 1)},
                             {"epoch", leases.integer(i, 2)},
                             {"expires_ms", leases.integer(i, 3)},
                             {"live", isTrue(leases, i, 4)}});
  return out;
}

}  // namespace hatp::server
