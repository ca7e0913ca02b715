#pragma once
// hatpd on DDS: takes WorldUpdate and ActionStatus samples and applies them through the
// Service exactly as POST /v1/sessions/{id}/updates does (schema check, sequence numbers and
// per-source deduplication, journal, beliefs, invalidation, replanning, events), and
// publishes the executor's PlanVersion and PlanDispatch samples. Every sample taken is
// answered with an UpdateAck (applied, duplicate or rejected) once its group is journaled or
// refused: the writer's proof that hatpd itself has it.
//
// Threads: one thread of the bridge waits on the readers (a waitset, no listener) and applies
// samples in arrival order, what arrived together for one session as one group (one journal
// commit, Service::updateGroup); the executor's thread writes plans and dispatches.
#include <atomic>
#include <deque>
#include <string>
#include <thread>
#include <vector>

#include "hatp/dds/dds_common.hpp"
#include "hatp/dds/executor.hpp"
#include "hatp/server/service.hpp"

namespace hatp::dds {

class DdsBridge : public ExecutionSink {
 public:
  DdsBridge(server::Service& service, const DdsOptions& options);  // throws DdsError
  ~DdsBridge() override;

  void start();
  void stop();

  void planVersion(const PlanVersionInfo& plan) override;
  void dispatch(const PlanVersionInfo& plan, const AgentDispatch& d) override;

  struct Counters {
    std::atomic<uint64_t> applied{0}, duplicates{0}, rejected{0};
  };
  const Counters& counters() const { return counters_; }

 private:
  void run();
  void apply(const std::string& session, nlohmann::json body, const std::string& what, AckKey key);
  void flush();
  // `told`: the reason given to the sample's writer in its UpdateAck (default `why`).
  void reject(const std::string& session, const std::string& what, const std::string& why,
              const AckKey& key, std::string told = "");
  void answer(Ack ack);
  void onUpdate(const hatp_dds_WorldUpdate& u);
  void onStatus(const hatp_dds_ActionStatus& s);

  server::Service& service_;
  Participant participant_;
  dds_entity_t updates_ = 0, statuses_ = 0, versions_ = 0, dispatches_ = 0, acks_ = 0;
  dds_entity_t waitset_ = 0, guard_ = 0;
  std::atomic<bool> stopping_{false};
  std::thread thread_;
  Counters counters_;
  struct Pending {
    std::string session;
    nlohmann::json body;
    std::string what;
    AckKey key;
  };
  std::vector<Pending> pending_;  // taken, not applied yet (bridge thread only)
  static constexpr size_t kMaxGroup = 256;
  // Answers kept (transient-local) for writers whose ack reader matched late; older ones are
  // unregistered so that hatpd's memory does not grow with the number of samples.
  std::deque<AckKey> answered_;  // bridge thread only
  static constexpr size_t kAcksKept = 1024;
};

}  // namespace hatp::dds
