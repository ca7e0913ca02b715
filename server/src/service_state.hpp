#pragma once
// The service's private state: domains, live sessions, plan jobs, and what a plan check hands
// to replanning. Shared by the files of server/src that implement Service.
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

namespace hatp::server {

using nlohmann::json;

// Automatic replans of a session allowed per applied update (or plan request): the first one,
// and two more when the world changes while they run. Beyond it the session is stalled until
// the next update (issue 18: a plan the check refused was replanned thousands of times a
// second).
constexpr int kReplansPerUpdate = 3;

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

struct Service::Session {
  std::string id, name, domainId;
  json spec;
  int64_t createdMs = 0;
  std::shared_ptr<const Model> model;
  std::shared_ptr<EventLog> events;
  // The GTP world of the session's `scene` (null without one); it has its own lock.
  std::shared_ptr<SessionGeometry> geometry;

  std::mutex mutex;  // guards everything below
  std::unique_ptr<State> world;
  std::map<EntityId, std::unique_ptr<State>> beliefs;
  int64_t lastSeq = 0;
  // The plan being executed: its job, version, the goal, which actions are done.
  std::string currentPlan;
  std::string goalText;
  json planOptions;
  int version = 0;
  std::vector<bool> done;
  bool invalid = false;
  bool replanPending = false;  // a replacement for the invalid plan is queued or running
  int activeJobs = 0;
  // The loop guard of automatic replanning: updates applied so far (a job records the count
  // when its world was taken, so a plan refused by the check is planned again only if the
  // world changed since), the automatic replans left before the next update or plan request,
  // and why no executable plan could be published since the last one (empty: not stalled).
  uint64_t updatesApplied = 0;
  int replansLeft = kReplansPerUpdate;
  std::string stalled;
  void updateApplied() {
    ++updatesApplied;
    replansLeft = kReplansPerUpdate;
  }
  // Per source, the last `source_seq` applied: each (source, source_seq) is applied once.
  std::map<std::string, int64_t> sourceSeqs;
  // Execution status of plan actions from the accepted action_status reports, per plan id and
  // action index. The reports are journaled with the decision taken (`_accepted`), so the
  // replay at recovery rebuilds it. A started action of a plan that is no longer current is
  // "carried": the current plan assumes its effects until it ends.
  enum class Run : uint8_t { Started, Succeeded, Failed };
  std::map<std::string, std::map<size_t, Run>> runs;
  // The domain's observability rules, compiled once (null when it has none).
  std::shared_ptr<const beliefs::BeliefModel> observability;
  bool observabilityCompiled = false;
  std::set<std::pair<std::string, size_t>> running;  // the Started entries of `runs`
  // What the update being applied changed in `runs` (to undo it when the journal fails).
  std::vector<std::tuple<std::string, size_t, std::optional<Run>>> runUndo;
  std::optional<Run> run(const std::string& plan, size_t action) const {
    auto p = runs.find(plan);
    if (p == runs.end()) return std::nullopt;
    auto a = p->second.find(action);
    return a == p->second.end() ? std::nullopt : std::optional<Run>(a->second);
  }
  void setRun(const std::string& plan, size_t action, std::optional<Run> r, bool undoable) {
    if (undoable) runUndo.emplace_back(plan, action, this->run(plan, action));
    if (r)
      runs[plan][action] = *r;
    else if (auto p = runs.find(plan); p != runs.end())
      p->second.erase(action);
    if (r == Run::Started)
      running.insert({plan, action});
    else
      running.erase({plan, action});
  }
  void undoRuns() {
    for (auto it = runUndo.rbegin(); it != runUndo.rend(); ++it)
      setRun(std::get<0>(*it), std::get<1>(*it), std::get<2>(*it), false);
    runUndo.clear();
  }
  const beliefs::BeliefModel* observed() {
    if (!observabilityCompiled) {
      observabilityCompiled = true;
      try {
        observability = beliefs::compileBeliefModel(*model);
        if (!observability->declared) observability.reset();
      } catch (const DiagnosticError&) {
      }
    }
    return observability.get();
  }
};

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
  std::string status = "queued";  // queued, running, succeeded, failed, cancelled
  json result;                    // the `hatp plan --json` object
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
    return status == "succeeded" || status == "failed" || status == "cancelled";
  }
};

struct Service::Invalidation {
  std::string planId, goalText, why;
  json options;
  int version = 0;
  std::unique_ptr<State> snapshot;  // the world to replan from
  uint64_t snapshotUpdates = 0;     // the session's updatesApplied when it was taken
};

// The entry of `m` named `id`, or null.
template <class T>
std::shared_ptr<T> findIn(std::map<std::string, std::shared_ptr<T>>& m, const std::string& id) {
  auto it = m.find(id);
  return it == m.end() ? nullptr : it->second;
}

}  // namespace hatp::server
