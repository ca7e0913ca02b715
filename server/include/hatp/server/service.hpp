#pragma once
// The server's logic, independent of HTTP: domains, live sessions (world and per-agent
// beliefs), the update journal, plan jobs on a bounded worker pool, events and replanning.
#include <boost/asio/io_context.hpp>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "hatp/model.hpp"
#include "hatp/search.hpp"
#include "hatp/server/event_log.hpp"
#include "hatp/server/session_geometry.hpp"
#include "hatp/server/store.hpp"

namespace hatp::server {

enum class JobStatus : uint8_t;  // a plan job's status (server/src/service_state.hpp)
class SessionOwnership;          // several nodes on one database (ownership.hpp)

// Snapshots of sessions and the retention of what they make redundant (docs/api.md,
// "Durability"; hatpd's --snapshot-*, --journal-keep, --plan-keep, --plan-max-age-s, --archive).
struct RetentionConfig {
  uint64_t snapshotEveryUpdates = 1000;  // a snapshot after this many updates (0: not by count)
  int64_t snapshotEveryMs = 60000;       // or this long after an update (0: not by time)
  int64_t journalKeep = 10000;           // updates kept behind a session's snapshot (-1: all)
  int64_t planKeep = 100;    // finished plan versions kept per session, newest first (-1: all)
  int64_t planMaxAgeMs = 0;  // plan versions older than this are pruned too (0: no limit)
  std::string archiveDir;    // pruned records appended here (JSON lines) first; empty: dropped
};

struct ServiceConfig {
  size_t workers = 2;             // plan worker threads
  size_t maxQueuedJobs = 64;      // beyond: 503 with Retry-After
  size_t maxJobsPerSession = 16;  // queued or running; beyond: 429
  int64_t defaultTimeLimitMs = 10000;
  int64_t maxTimeLimitMs = 120000;
  int64_t maxWaitMs = 60000;    // long-poll cap
  size_t maxEventsKept = 1000;  // per session, for Last-Event-ID resume
  std::string authToken;        // empty: no authentication
  RetentionConfig retention;
};

struct Request {
  std::string method;
  std::string path;                          // without the query
  std::map<std::string, std::string> query;  // decoded
  std::string body;
  std::string authorization;  // the Authorization header
  std::string lastEventId;    // the Last-Event-ID header
};

struct Response {
  int status = 200;
  nlohmann::json body;
  // Already serialized JSON, sent instead of `body` when set (results kept as text).
  std::shared_ptr<const std::string> raw;
  std::vector<std::pair<std::string, std::string>> headers;
};

class Service {
 public:
  Service(boost::asio::io_context& io, std::unique_ptr<Store> store, ServiceConfig config,
          FunctionRegistry registry = FunctionRegistry());
  ~Service();

  // Rebuilds domains, sessions (replaying their journals) and plan records from the store.
  void recover();
  // Several nodes on one database: which sessions this one serves (not owned; null: all).
  // Requests for other sessions are redirected to their owner (cluster_routes.cpp).
  void setOwnership(SessionOwnership* ownership) { ownership_ = ownership; }
  // Reloads one session (and any domain this node has not seen) from the store: this node took
  // it over from another.
  void adoptSession(const std::string& id);
  // With an ownership: the answer for a request about session `id` that another node serves
  // (307 to it, or 503 when no node can), or nullopt when this node serves it.
  std::optional<Response> servedElsewhere(const std::string& id, const Request& request);
  // Adds a domain and a session from HATP text unless a domain of that name exists.
  void ensureDefault(const std::string& name, const std::string& domain, const std::string& state,
                     const std::string& sessionName);

  // Handles every route but the event stream. `done` is called exactly once, possibly later
  // (long-poll, synchronous planning) and possibly on another thread.
  void handle(const Request& request, std::function<void(Response)> done);

  // The event stream of a session (authorisation checked by the caller via `authorized`).
  std::shared_ptr<EventLog> events(const std::string& sessionId);
  bool authorized(const Request& request) const;

  // Cancels running jobs and stops the workers.
  void shutdown();

  size_t queuedJobs() const;

  // For front ends other than HTTP (server/dds): the updates route with a body already
  // valid against update_request (same ordering, deduplication, journal, events, replanning).
  Response update(const std::string& sessionId, const nlohmann::json& body);
  // Group commit: the updates one after the other, as `update` would (each its own sequence
  // number, deduplication, journal entry and event, the plan checked after each, invalidation
  // and replan after the update that caused it), journaled in one transaction. One answer per
  // body.
  std::vector<Response> updateGroup(const std::string& sessionId,
                                    const std::vector<nlohmann::json>& bodies);
  // The plan a session executes, as the execution layer needs it. `result` (the plan job's
  // result: actions, streams, order...) is filled only when the plan is not `knownPlan`.
  struct ExecutionView {
    std::string plan, goal, replaces;
    int version = 0;
    bool invalid = false, replanPending = false;
    std::vector<bool> done;
    std::vector<bool> running;  // reported started, not ended (survives restarts: journaled)
    // Started actions of replaced plans, not ended: the plan assumes their effects, so nothing
    // of it is to be started before they end.
    std::vector<std::pair<std::string, uint32_t>> carried;
    nlohmann::json options, result;
  };
  std::optional<ExecutionView> executionView(const std::string& sessionId,
                                             const std::string& knownPlan);
  // Called (on the caller's thread) with every session that exists now and, later, with each
  // new one, so that a module can subscribe to all sessions' events.
  void watchSessions(std::function<void(const std::string&, std::shared_ptr<EventLog>)> watcher);

 private:
  struct Domain;
  struct Session;
  struct Job;

  // Routes.
  Response health() const;
  Response postDomain(const nlohmann::json& body);
  Response listDomains();
  Response getDomain(const std::string& id);
  Response deleteDomain(const std::string& id);
  Response postSession(const nlohmann::json& body);
  Response listSessions();
  Response getSession(const std::string& id);
  Response deleteSession(const std::string& id);
  Response getBeliefs(const std::string& id, const std::string& agent);
  Response getDivergences(const std::string& id);
  Response getOccupancy(const std::string& id, bool keys);
  Response postUpdate(const std::string& id, const nlohmann::json& body);
  void postPlan(const std::string& sessionId, const nlohmann::json& body,
                std::function<void(Response)> done);
  void getPlan(const std::string& id, int64_t waitMs, std::function<void(Response)> done);
  Response deletePlan(const std::string& id);
  void postStatelessPlan(const nlohmann::json& body, std::function<void(Response)> done);
  void postStatelessHddl(const nlohmann::json& body, std::function<void(Response)> done);
  // A stateless job's answer: its result, once finished; the job is then forgotten.
  void answerWhenFinished(const std::shared_ptr<Job>& job, std::function<void(Response)> done);

  // recover() for everything, adoptSession for one session (`only`).
  void restore(const std::string& only);
  // Compiles the stored domains (with `onlyNew`, those not loaded yet); the largest id number.
  uint64_t loadDomains(bool onlyNew);
  // The cluster's checks before a route's handler (cluster_routes.cpp): a redirect, or the
  // answer callback wrapped to lease and release sessions created and deleted here.
  std::optional<Response> clusterCheck(const Request& request,
                                       const std::vector<std::string>& parts,
                                       std::function<void(Response)>& done);
  Response clusterView();

  // Helpers.
  std::shared_ptr<Domain> compileDomain(const std::string& id, const std::string& name,
                                        const std::string& source, Response* error,
                                        bool newDomain = false);
  std::shared_ptr<Session> buildSession(const StoredSession& stored, Response* error);
  // Applies an update to the session; returns an error response or nullopt (what it changed
  // then is for the caller's Session::Savepoint to undo).
  std::optional<Response> applyUpdate(Session& s, const nlohmann::json& body, bool replaying,
                                      nlohmann::json* summary);
  // Every update goes this way (the route, `update`, `updateGroup`): one answer per body.
  std::vector<Response> applyUpdates(const std::string& sessionId,
                                     std::span<const nlohmann::json> bodies);
  std::shared_ptr<Job> submit(std::shared_ptr<Session> session, std::shared_ptr<const Model> model,
                              std::unique_ptr<State> state, Goal goal, std::string goalText,
                              const nlohmann::json& options, Response* error,
                              const std::string& replaces = "", bool hddl = false,
                              uint64_t snapshotUpdates = 0,
                              const std::map<EntityId, State>* beliefs = nullptr);
  void workerLoop();
  void runJob(const std::shared_ptr<Job>& job);
  // The job's end (status succeeded, failed or cancelled): the session's current plan, the
  // stored record, events, then the waiters.
  void finishJob(const std::shared_ptr<Job>& job, JobStatus status);
  nlohmann::json jobJson(const Job& job, bool withResult = true) const;
  // jobJson as an answer; a finished job's result is spliced in from its serialized text.
  Response jobResponse(const Job& job) const;
  void checkPlanStillValid(const std::shared_ptr<Session>& s, const std::string& reason);
  struct Invalidation;
  // Under the session's lock: why `actions` (those not `done`) do not apply to the session's
  // world now (and, `withBeliefs`, to the tracked agents' beliefs), or empty.
  // The geometric predicates answer from the stored solutions of plan `planId` (when it has
  // them: SessionGeometry::useStoredAnswers).
  std::string replayPlan(Session& s, const std::string& planId, const nlohmann::json& actions,
                         const std::vector<bool>& done, bool withBeliefs, bool candidate);
  // Under the session's lock, after updates were applied to its geometry: the stored geometric
  // solutions of plan `planId` (the current one, or with `candidate` one about to replace it)
  // re-checked where the scene or the occupancy changed; why the first broken one breaks the
  // plan ("action 1 (Navigate(R1, WA, L3)): canNavigate(R1, WA, L3): base path at ... in
  // collision with occupancy map ..."), or empty; `report` gets the re-check's JSON.
  std::string geometricCheck(Session& s, const std::string& planId, const nlohmann::json& actions,
                             const std::vector<bool>& done, bool candidate, nlohmann::json* report);
  // The current plan checked geometrically (geometricCheck) and marked invalid if broken.
  std::unique_ptr<Invalidation> geometricPlanCheck(Session& s);
  // The running actions (those of replaced plans, and with `current` those of the current
  // plan too) as the session's geometry assumes them.
  std::vector<SessionGeometry::Running> runningActions(Session& s, bool current);
  // Under the session's lock: checks the current plan (remaining actions replayed after the
  // running actions of replaced plans) and marks it invalid; what to announce and replan then.
  std::unique_ptr<Invalidation> planCheck(Session& s, const std::string& reason);
  std::unique_ptr<Invalidation> invalidation(Session& s, const std::string& planId,
                                             const std::string& goalText,
                                             const nlohmann::json& options, const std::string& why);
  bool markStalled(Session& s, const std::string& why);
  void publishStall(Session& s, const std::string& planId, const std::string& why);
  // Outside the lock: announces the invalidation and submits the new version.
  void replan(const std::shared_ptr<Session>& s, std::unique_ptr<Invalidation> inv);
  // Applies the effects of the session's running actions to `world` and `beliefs`: those of
  // replaced plans, and with `current` those of the current plan too.
  void assumeRunning(Session& s, State& world, const std::map<EntityId, State*>& beliefs,
                     bool current);
  // Snapshots and retention (snapshot.cpp).
  StoredSnapshot encodeSnapshot(Session& s);  // under the session's lock
  bool snapshotRestorable(const Session& s) const;
  // Under the session's lock, on a session fresh from buildSession whose plan records are
  // loaded: its state as the snapshot says. Why not, or empty (then nothing is to be used).
  std::string restoreSnapshot(Session& s, const StoredSnapshot& snap);
  // A snapshot of the session if one is due (or, `force`, if anything changed since the last);
  // then the retention behind it. True when one was written.
  bool takeSnapshot(const std::shared_ptr<Session>& s, bool force);
  void prunePlans(Session& s);
  void pruneJournal(const std::string& sessionId, int64_t seq);
  // At recovery: the session's journal after `afterSeq`, page by page; how many entries.
  uint64_t replayJournal(Session& s, int64_t afterSeq);
  void snapshotLoop();
  void snapshotAll(bool force);
  void stopSnapshots();
  // Under the session's lock, after updates were journaled: counts them towards a snapshot.
  void noteJournaled(Session& s, size_t updates);
  // Calls `fn` with each running action (as assumeRunning picks them): the plan's action, its
  // action id and its frame.
  void eachRunning(Session& s, bool current,
                   const std::function<void(const nlohmann::json& planAction, uint32_t id,
                                            std::vector<Value>& frame)>& fn);
  std::string newId(char prefix);
  std::shared_ptr<const Model> cachedModel(const std::string& key);
  void cacheModel(const std::string& key, std::shared_ptr<const Model> model);

  boost::asio::io_context& io_;
  std::unique_ptr<Store> store_;
  SessionOwnership* ownership_ = nullptr;
  ServiceConfig config_;
  FunctionRegistry registry_;

  mutable std::mutex mutex_;  // guards the maps and counters below
  std::map<std::string, std::shared_ptr<Domain>> domains_;
  std::map<std::string, std::shared_ptr<Session>> sessions_;
  std::map<std::string, std::shared_ptr<Job>> jobs_;
  uint64_t nextId_ = 1;
  uint64_t idCeiling_ = 0;  // ids below it are reserved in the store
  std::function<void(const std::string&, std::shared_ptr<EventLog>)> sessionWatcher_;

  std::mutex queueMutex_;
  std::condition_variable queueCv_;
  std::deque<std::shared_ptr<Job>> queue_;
  bool stopping_ = false;
  std::vector<std::thread> workers_;
  std::chrono::steady_clock::time_point started_;
  std::mutex snapshotMutex_;
  std::condition_variable snapshotCv_;
  bool snapshotWake_ = false, snapshotStop_ = false;
  std::thread snapshotter_;
  std::mutex cacheMutex_;
  std::deque<std::pair<std::string, std::shared_ptr<const Model>>> modelCache_;  // stateless plans
};

}  // namespace hatp::server
