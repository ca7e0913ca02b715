#pragma once
// The service's private state: domains, plan jobs (sessions: session.hpp), and what a plan check
// hands to replanning. Shared by the files of server/src that implement Service.
#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "hatp/beliefs/belief_model.hpp"
#include "hatp/model.hpp"
#include "hatp/search.hpp"
#include "hatp/server/service.hpp"
#include "hatp/server/session_geometry.hpp"
#include "hatp/state.hpp"
#include "session.hpp"

namespace hatp::server {

using nlohmann::json;

// What a plan was made with decides what the live check replays: a belief-blind plan never
// modelled the agents' beliefs, so they do not invalidate it (docs/api.md, "Replanning").
inline bool beliefAware(const nlohmann::json& options) {
  return options.is_object() && options.value("belief_aware", false);
}

struct Service::Domain {
  std::string id, name, source;
  int64_t createdMs = 0;
  json summary;
};

// A plan job's life: queued, running, then one of the three ends.
enum class JobStatus : uint8_t { Queued, Running, Succeeded, Failed, Cancelled };
// As the API and the stored records spell it ("queued", "running", "succeeded"...).
const char* jobStatusName(JobStatus status);
// A stored record's status; a name it does not know is taken for an unfinished job.
JobStatus jobStatusNamed(const std::string& name);

struct Service::Job {
  std::string id, sessionId;
  std::shared_ptr<const Model> model;
  std::unique_ptr<State> state;
  Goal goal;
  std::string goalText;
  json options;
  SearchOptions search;
  // "belief_aware": the observability rules, and the session's beliefs of the tracked agents
  // when the job was submitted (their initial beliefs in the search).
  std::shared_ptr<const beliefs::BeliefModel> beliefModel;
  std::map<EntityId, State> beliefs;
  std::atomic<bool> cancel{false};
  JobStatus status = JobStatus::Queued;
  json result;  // the `hatp plan --json` object
  // `result` serialized once when the job finishes: answers splice it in instead of copying
  // and dumping the tree again for every reader.
  std::shared_ptr<const std::string> resultText;
  bool hddl = false;  // an HDDL problem: HDDL search settings, the IPC plan text in the result
  int version = 0;
  std::string replaces;         // the plan this one replaces (replanning)
  uint64_t sessionUpdates = 0;  // the session's updatesApplied when the job was queued
  // Why the session's plan check refused this plan when it was found (it then did not become
  // the plan being executed); empty when it was adopted or is not a session's.
  std::string refused;
  int64_t createdMs = 0, startedMs = 0, finishedMs = 0;
  std::vector<std::function<void(Response)>> waiters;  // long-polls: the job's envelope
  // Stateless requests: they answer with the result text alone, so no envelope is built.
  std::vector<std::function<void()>> resultWaiters;
  bool finished() const {
    return status == JobStatus::Succeeded || status == JobStatus::Failed ||
           status == JobStatus::Cancelled;
  }
};

struct Service::Invalidation {
  std::string planId, goalText, why;
  json options;
  int version = 0;
  std::unique_ptr<State> snapshot;  // the world to replan from
  // Belief-aware: the beliefs to replan from, the running actions' effects applied to them
  // by observability as to the snapshot (issue 18, defect 3).
  std::map<EntityId, State> beliefs;
  uint64_t snapshotUpdates = 0;  // the session's updatesApplied when it was taken
  json geometry;                 // a geometric invalidation: the re-check's report
};

// The entry of `m` named `id`, or null.
template <class T>
std::shared_ptr<T> findIn(std::map<std::string, std::shared_ptr<T>>& m, const std::string& id) {
  auto it = m.find(id);
  return it == m.end() ? nullptr : it->second;
}

}  // namespace hatp::server
