#pragma once
// Execute mode: for every session whose current plan was asked with the option
// `"execute": true`, the executor follows the session's events and tells each agent of the
// plan what to do next. An action is ready when every action ordered before it (the plan's
// reduced partial order: causal links and the agent's own stream) has succeeded and it has not
// been started; started actions are running until they succeed. Failures and world changes
// that break the rest of the plan are the Service's business (invalidation, replanning from
// the current world, done actions kept in the world); the executor then dispatches the new
// version. Output goes to the session's event stream ("execution", "dispatch") and to sinks
// (the DDS bridge publishes PlanVersion and PlanDispatch).
//
// Threads: event listeners only queue; one thread of the executor reads the Service and
// publishes. Agents get a dispatch only when what they should do changes.
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "hatp/server/service.hpp"

namespace hatp::dds {

enum class ExecState { Executing, Invalid, Completed, Failed };
const char* execStateName(ExecState s);

struct ExecAction {
  uint32_t id = 0;
  std::string name;
  std::vector<std::string> args, agents;  // agents: the actor first
  double cost = 0, duration = 0;
};

// A plan as the executor uses it, parsed once per plan version.
struct ExecPlan {
  std::vector<ExecAction> actions;
  std::vector<std::pair<uint32_t, uint32_t>> order;                    // before -> after
  std::vector<std::vector<uint32_t>> predecessors;                     // per action
  std::vector<std::pair<std::string, std::vector<uint32_t>>> streams;  // per agent, plan order
};
// From a plan job's result (the `hatp plan --json` object with the team view). Without the
// team view ("order"/"streams" missing), the plan is executed in its total order.
std::shared_ptr<const ExecPlan> parseExecPlan(const nlohmann::json& result);

struct PlanVersionInfo {
  std::string session, plan, goal, replaces, reason;
  int version = 0;
  ExecState state = ExecState::Executing;
  std::shared_ptr<const ExecPlan> steps;
  std::vector<uint32_t> done;  // ids of succeeded actions
  int64_t timestampNs = 0;
};

struct AgentDispatch {
  std::string session, agent, plan;
  int version = 0;
  ExecState state = ExecState::Executing;
  std::vector<uint32_t> ready, running;
  // Running actions of replaced plans (plan, action): nothing is ready before they end.
  std::vector<std::pair<std::string, uint32_t>> heldBy;
  uint32_t remaining = 0;
  int64_t dispatchSeq = 0;
  int64_t timestampNs = 0;
  bool sameWork(const AgentDispatch& o) const {
    return plan == o.plan && version == o.version && state == o.state && ready == o.ready &&
           running == o.running && remaining == o.remaining && heldBy == o.heldBy;
  }
};

// What one agent should do in `plan` (pure: tests and the executor use it). With `hold`
// (actions of a replaced plan still run, and the plan assumes their effects), nothing is ready.
AgentDispatch computeDispatch(const ExecPlan& plan, const std::string& agent,
                              const std::vector<bool>& done, const std::set<uint32_t>& started,
                              ExecState state, bool hold = false);

class ExecutionSink {
 public:
  virtual ~ExecutionSink() = default;
  virtual void planVersion(const PlanVersionInfo& plan) = 0;
  virtual void dispatch(const PlanVersionInfo& plan, const AgentDispatch& d) = 0;
};

class Executor {
 public:
  explicit Executor(server::Service& service);
  ~Executor();
  Executor(const Executor&) = delete;
  Executor& operator=(const Executor&) = delete;

  void addSink(ExecutionSink* sink);  // before start()
  // Follows every session (existing ones are dispatched again at once: a restarted server
  // resumes execution).
  void start();
  void stop();
  // Forces every session to be dispatched again (a new subscriber appeared).
  void refreshAll();

 private:
  struct SessionExec {
    std::shared_ptr<server::EventLog> log;
    uint64_t token = 0;
    std::string plan;  // the plan parsed below
    std::shared_ptr<const ExecPlan> parsed;
    std::string replaces, goal, reason;
    bool replanFailed = false;  // a plan job failed since this plan became current
    int version = 0;
    bool versionSent = false;
    ExecState lastState = ExecState::Executing;
    std::vector<uint32_t> lastDone;
    std::string lastPlanSent;
    std::map<std::string, AgentDispatch> lastSent;  // per agent
    int64_t dispatchSeq = 0;
  };
  struct Item {
    std::string session;
    std::string type;  // event type, "" to refresh only
    nlohmann::json data;
  };
  // HATP_EXEC_TRACE=1: when each step of a replan was published (the listeners run on the
  // publishing thread), from the update that broke the plan to the new version's dispatch;
  // a summary per step is logged at stop().
  using Clock = std::chrono::steady_clock;
  struct Trace {
    Clock::time_point applied, invalidated, queued, started, found;
    bool active = false;
  };
  bool tracing_ = false;
  std::map<std::string, Trace> traces_;                 // per session, guarded by mutex_
  std::map<std::string, std::vector<double>> stepsMs_;  // executor thread only
  void traceEvent(const std::string& session, const std::string& type);
  void traceDispatched(const std::string& session);

  void watch(const std::string& session, std::shared_ptr<server::EventLog> log);
  void run();
  void handle(const Item& item);
  void refresh(const std::string& id, SessionExec& s);
  void publishVersion(SessionExec& s, const PlanVersionInfo& info);

  server::Service& service_;
  std::vector<ExecutionSink*> sinks_;

  std::mutex mutex_;  // guards queue_, stopping_, logs_
  std::condition_variable cv_;
  std::vector<Item> queue_;
  bool stopping_ = false;
  std::map<std::string, std::pair<std::shared_ptr<server::EventLog>, uint64_t>> logs_;

  std::map<std::string, SessionExec> sessions_;  // executor thread only
  std::thread thread_;
};

}  // namespace hatp::dds
