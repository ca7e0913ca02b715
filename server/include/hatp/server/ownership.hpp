#pragma once
// Which sessions this hatpd serves, when several share one database (the cluster, cluster.hpp).
// The Service asks before it serves a session's route and tells of sessions it creates and
// deletes; with no ownership set (one hatpd alone) it serves every session.
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

namespace hatp::server {

class SessionOwnership {
 public:
  virtual ~SessionOwnership() = default;
  // nullopt: this node serves the session now (it holds its lease, or has just taken a free
  // one). Otherwise the base URL (http://HOST:PORT) of the node that does, for a redirect, or
  // an empty string when no live node holds it and this one could not take it.
  virtual std::optional<std::string> servedElsewhere(const std::string& sessionId) = 0;
  // A session created here (its record is in the store): this node leases it.
  virtual void created(const std::string& sessionId) = 0;
  virtual void deleted(const std::string& sessionId) = 0;
  // For GET /v1/health: the node id, the sessions it owns, the database state.
  virtual nlohmann::json health() = 0;
  // For GET /v1/cluster: the nodes and the leases.
  virtual nlohmann::json describe() = 0;
};

}  // namespace hatp::server
