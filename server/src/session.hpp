#pragma once
// A live session: its world, the agents' beliefs, its scene, the plan it executes and the
// bookkeeping of updates; Session::Savepoint undoes an update that cannot be kept.
#include <cstdint>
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
#include "hatp/server/service.hpp"
#include "hatp/server/session_geometry.hpp"
#include "hatp/state.hpp"

namespace hatp::server {

// Automatic replans of a session allowed per applied update (or plan request): the first one,
// and two more when the world changes while they run. Beyond it the session is stalled until
// the next update (issue 18: a plan the check refused was replanned thousands of times a
// second).
constexpr int kReplansPerUpdate = 3;
struct Service::Session {
  class Savepoint;

  std::string id, name, domainId;
  nlohmann::json spec;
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
  nlohmann::json planOptions;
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
  // Snapshots (snapshot.cpp): updates journaled since the last one and since when, the seq of
  // the last one, and the plan version at the last pruning of plan versions.
  uint64_t unsnapshotted = 0;
  int64_t unsnapshottedSinceMs = 0;
  int64_t snapshotSeq = 0;
  int versionAtPrune = 0;
  // Per source, the last `source_seq` applied: each (source, source_seq) is applied once.
  std::map<std::string, int64_t> sourceSeqs;
  void setSourceSeq(const std::string& source, int64_t seq);
  // Execution status of plan actions from the accepted action_status reports, per plan id and
  // action index. The reports are journaled with the decision taken (`_accepted`), so the
  // replay at recovery rebuilds it. A started action of a plan that is no longer current is
  // "carried": the current plan assumes its effects until it ends.
  enum class Run : uint8_t { Started, Succeeded, Failed };
  std::map<std::string, std::map<size_t, Run>> runs;
  std::set<std::pair<std::string, size_t>> running;  // the Started entries of `runs`
  std::optional<Run> run(const std::string& plan, size_t action) const;
  void setRun(const std::string& plan, size_t action, std::optional<Run> r);
  // The domain's observability rules, compiled once (null when it has none).
  const beliefs::BeliefModel* observed();

 private:
  std::shared_ptr<const beliefs::BeliefModel> observability_;
  bool observabilityCompiled_ = false;
  // What setRun and setSourceSeq changed since the last Savepoint::commit, for its rollback
  // (the other bookkeeping is restored by value; states through their trails).
  std::vector<std::tuple<std::string, size_t, std::optional<Run>>> runUndo_;
  std::vector<std::pair<std::string, std::optional<int64_t>>> sourceUndo_;
  void putRun(const std::string& plan, size_t action, std::optional<Run> r);
};

// Everything an update may change in a session, taken under its lock: the world, the beliefs
// and the scene (their marks), the done set, invalid and replanPending, the sequence numbers,
// the run bookkeeping and the replan guard. Destroyed without keep() or commit(), it puts them
// all back: an update that fails half-way, or whose journal write fails, changes nothing.
// Savepoints nest: keep() leaves the changes to the enclosing one to commit or undo.
class Service::Session::Savepoint {
 public:
  explicit Savepoint(Session& s);
  ~Savepoint();
  Savepoint(const Savepoint&) = delete;
  Savepoint& operator=(const Savepoint&) = delete;
  void keep();    // the changes stay, still undone by an enclosing savepoint
  void commit();  // the changes stay for good: trails and undo logs cleared
  void rollback();

 private:
  Session& s_;
  bool open_ = true;
  size_t worldMark_, geometryMark_, runUndoMark_, sourceUndoMark_;
  std::vector<size_t> beliefMarks_;
  std::vector<bool> done_;
  bool invalid_, replanPending_;
  int64_t lastSeq_;
  uint64_t updatesApplied_;
  int replansLeft_;
};

}  // namespace hatp::server
