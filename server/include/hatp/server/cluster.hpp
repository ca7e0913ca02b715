#pragma once
// Several hatpd on one PostgreSQL database (`--store postgresql://... --node-id N --advertise
// HOST:PORT`). Each node has a row in `nodes` (its advertised address, a heartbeat); each live
// session is owned by one node at a time through a row in `leases` (owner, epoch, expiry). The
// owner renews its leases with every heartbeat (a third of the lease time); a lease that
// expires is taken over by another live node, whose epoch is one more. Times are the
// database's clock, so the nodes' clocks need not agree.
//
// Fencing: a node trusts its leases only until the start of its last successful renewal plus
// the lease time less a margin, measured on its own monotonic clock. A node cut off from the
// database thus stops serving its sessions before the database lets another node take them.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>

#include "hatp/server/ownership.hpp"

namespace hatp::server {

namespace pg {
class Pool;
}

struct ClusterConfig {
  std::string nodeId;     // unique among the nodes of one database
  std::string advertise;  // HOST:PORT where clients and other nodes reach this node
  int64_t leaseMs = 10000;
};

class Cluster final : public SessionOwnership {
 public:
  // Connects (the schema must exist: open the store first). Throws StoreError.
  Cluster(const std::string& conninfo, ClusterConfig config);
  ~Cluster() override;
  Cluster(const Cluster&) = delete;
  Cluster& operator=(const Cluster&) = delete;

  // Registers the node, takes its leases back (a restart with the same node id) and starts
  // the heartbeat. `adopt` is called, on the heartbeat thread, with each session this node
  // takes over from another (its state is to be reloaded from the store).
  void start(std::function<void(const std::string&)> adopt);
  void stop();
  // A clean shutdown: gives up every lease at once, so that the other nodes need not wait for
  // them to expire.
  void releaseAll();

  std::optional<std::string> servedElsewhere(const std::string& sessionId) override;
  void created(const std::string& sessionId) override;
  void deleted(const std::string& sessionId) override;
  nlohmann::json health() override;
  nlohmann::json describe() override;

  // Tests and tools.
  bool owns(const std::string& sessionId);
  std::set<std::string> owned();
  // One heartbeat now (renew, then take over expired leases); false if the database failed.
  bool heartbeat();
  const ClusterConfig& config() const { return config_; }

 private:
  using Clock = std::chrono::steady_clock;
  // Takes the session's lease if it is free, expired or already this node's: its epoch, or 0.
  int64_t acquire(const std::string& sessionId);
  // Acquires and, when it was another's (or of unknown state here), reloads the session; true
  // when this node owns it then.
  bool take(const std::string& sessionId, const char* why);
  void takeOver();
  void loop();
  bool trusted(Clock::time_point now) const;  // under mu_

  ClusterConfig config_;
  std::unique_ptr<pg::Pool> pool_;
  std::function<void(const std::string&)> adopt_;

  std::mutex mu_;
  std::map<std::string, int64_t> leases_;  // owned session -> epoch
  std::set<std::string> adopting_;         // acquired, being reloaded: not served yet
  std::mutex takeMu_;                      // one take at a time
  Clock::time_point trustedUntil_{};
  std::string dbError_;  // the last failure of the database, empty when the last call worked
  int64_t heartbeats_ = 0;

  std::thread thread_;
  std::mutex loopMu_;
  std::condition_variable loopCv_;
  bool stopping_ = false;
};

}  // namespace hatp::server
