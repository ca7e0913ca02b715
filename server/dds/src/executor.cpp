#include "hatp/dds/executor.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <limits>

namespace hatp::dds {

using nlohmann::json;

const char* execStateName(ExecState s) {
  switch (s) {
    case ExecState::Executing:
      return "executing";
    case ExecState::Invalid:
      return "invalid";
    case ExecState::Completed:
      return "completed";
    case ExecState::Failed:
      return "failed";
  }
  return "unknown";
}

static int64_t nowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::shared_ptr<const ExecPlan> parseExecPlan(const json& result) {
  auto p = std::make_shared<ExecPlan>();
  const json empty = json::array();
  const json& actions = result.contains("actions") ? result["actions"] : empty;
  for (size_t i = 0; i < actions.size(); ++i) {
    const json& a = actions[i];
    ExecAction x;
    x.id = static_cast<uint32_t>(i);
    x.name = a.value("name", "");
    for (const auto& v : a.value("args", json::array()))
      x.args.push_back(v.is_string() ? v.get<std::string>() : v.dump());
    for (const auto& v : a.value("agents", json::array()))
      if (v.is_string()) x.agents.push_back(v.get<std::string>());
    x.cost = a.value("cost", 0.0);
    x.duration = a.value("duration", 0.0);
    p->actions.push_back(std::move(x));
  }
  uint32_t n = static_cast<uint32_t>(p->actions.size());
  if (result.contains("order") && result["order"].is_array() && result.contains("streams")) {
    for (const auto& e : result["order"]) {
      uint32_t from = e[0].get<uint32_t>(), to = e[1].get<uint32_t>();
      if (from < n && to < n && from < to) p->order.emplace_back(from, to);
    }
    for (auto& [agent, ids] : result["streams"].items()) {
      std::vector<uint32_t> stream;
      for (const auto& id : ids)
        if (id.get<uint32_t>() < n) stream.push_back(id.get<uint32_t>());
      p->streams.emplace_back(agent, std::move(stream));
    }
  } else {
    // No team view: the plan's total order, streams from each action's agents.
    std::map<std::string, std::vector<uint32_t>> streams;
    for (uint32_t i = 0; i < n; ++i) {
      if (i > 0) p->order.emplace_back(i - 1, i);
      for (const auto& a : p->actions[i].agents) streams[a].push_back(i);
    }
    for (auto& [agent, ids] : streams) p->streams.emplace_back(agent, std::move(ids));
  }
  p->predecessors.resize(n);
  for (auto [from, to] : p->order) p->predecessors[to].push_back(from);
  return p;
}

AgentDispatch computeDispatch(const ExecPlan& plan, const std::string& agent,
                              const std::vector<bool>& done, const std::set<uint32_t>& started,
                              ExecState state, bool hold) {
  AgentDispatch d;
  d.agent = agent;
  d.state = state;
  for (const auto& [name, stream] : plan.streams) {
    if (name != agent) continue;
    for (uint32_t id : stream) {
      bool isDone = id < done.size() && done[id];
      if (isDone) continue;
      ++d.remaining;
      if (started.count(id)) {
        d.running.push_back(id);
        continue;
      }
      if (state != ExecState::Executing || hold) continue;
      bool ready = std::all_of(plan.predecessors[id].begin(), plan.predecessors[id].end(),
                               [&](uint32_t p) { return p < done.size() && done[p]; });
      if (ready) d.ready.push_back(id);
    }
  }
  return d;
}

Executor::Executor(server::Service& service) : service_(service) {
  const char* trace = std::getenv("HATP_EXEC_TRACE");
  tracing_ = trace && *trace && std::string(trace) != "0";
}

void Executor::traceEvent(const std::string& session, const std::string& type) {
  auto now = Clock::now();
  std::lock_guard lock(mutex_);
  Trace& t = traces_[session];
  if (type == "update_applied" && !t.active) {
    t.applied = now;
  } else if (type == "plan_invalidated" && !t.active) {
    t.active = true;
    t.invalidated = t.queued = t.started = t.found = now;
  } else if (t.active && type == "plan_queued") {
    t.queued = now;
  } else if (t.active && type == "progress") {
    t.started = now;
  } else if (t.active && type == "plan_found") {
    t.found = now;
  }
}

void Executor::traceDispatched(const std::string& session) {
  Trace t;
  {
    std::lock_guard lock(mutex_);
    auto it = traces_.find(session);
    if (it == traces_.end() || !it->second.active) return;
    t = it->second;
    it->second.active = false;
  }
  auto ms = [](Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
  };
  auto now = Clock::now();
  stepsMs_["1 update applied -> plan invalidated"].push_back(ms(t.applied, t.invalidated));
  stepsMs_["2 invalidated -> replan queued"].push_back(ms(t.invalidated, t.queued));
  stepsMs_["3 queued -> worker started"].push_back(ms(t.queued, t.started));
  stepsMs_["4 worker started -> plan found"].push_back(ms(t.started, t.found));
  stepsMs_["5 plan found -> dispatched"].push_back(ms(t.found, now));
  stepsMs_["6 total"].push_back(ms(t.applied, now));
}

Executor::~Executor() {
  stop();
}

void Executor::addSink(ExecutionSink* sink) {
  sinks_.push_back(sink);
}

void Executor::start() {
  thread_ = std::thread([this] { run(); });
  service_.watchSessions([this](const std::string& id, std::shared_ptr<server::EventLog> log) {
    watch(id, std::move(log));
  });
}

void Executor::stop() {
  {
    std::lock_guard lock(mutex_);
    if (stopping_) return;
    stopping_ = true;
    for (auto& [id, entry] : logs_) entry.first->unsubscribe(entry.second);
    logs_.clear();
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  for (auto& [step, v] : stepsMs_) {
    if (v.empty()) continue;
    std::sort(v.begin(), v.end());
    auto at = [&](double q) {
      return v[std::min(v.size() - 1, static_cast<size_t>(q * v.size()))];
    };
    spdlog::info("exec trace: {:<40} n {:>5} p50 {:8.3f} ms p90 {:8.3f} p99 {:8.3f} max {:8.3f}",
                 step, v.size(), at(0.5), at(0.9), at(0.99), v.back());
  }
}

void Executor::refreshAll() {
  std::lock_guard lock(mutex_);
  for (auto& [id, entry] : logs_) queue_.push_back({id, "", json()});
  cv_.notify_one();
}

void Executor::watch(const std::string& session, std::shared_ptr<server::EventLog> log) {
  std::vector<server::Event> backlog;  // only new events are wanted
  uint64_t token = log->subscribe(
      std::numeric_limits<uint64_t>::max() - 1,
      [this, session](const server::Event& ev) {
        if (tracing_) traceEvent(session, ev.type);
        // Our own output comes back through the log: not a reason to dispatch again.
        if (ev.type == "dispatch" || ev.type == "execution" || ev.type == "progress" ||
            ev.type == "plan_queued")
          return;
        std::lock_guard lock(mutex_);
        queue_.push_back({session, ev.type, ev.data});
        cv_.notify_one();
      },
      backlog);
  std::lock_guard lock(mutex_);
  if (stopping_) {
    log->unsubscribe(token);
    return;
  }
  logs_[session] = {log, token};
  queue_.push_back({session, "", json()});  // resume execution after a restart
  cv_.notify_one();
}

void Executor::run() {
  std::vector<Item> items;
  while (true) {
    {
      std::unique_lock lock(mutex_);
      cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      items.swap(queue_);
    }
    std::set<std::string> dirty;
    for (const Item& item : items) {
      if (item.type == "closed") {
        sessions_.erase(item.session);
        {
          std::lock_guard lock(mutex_);
          logs_.erase(item.session);
        }
        dirty.erase(item.session);
        continue;
      }
      handle(item);
      dirty.insert(item.session);
    }
    items.clear();
    for (const auto& id : dirty) {
      try {
        refresh(id, sessions_[id]);
      } catch (const std::exception& e) {
        spdlog::error("execution of session {}: {}", id, e.what());
      }
    }
  }
}

void Executor::handle(const Item& item) {
  SessionExec& s = sessions_[item.session];
  // Which actions run is the Service's (executionView): it survives restarts.
  if (item.type == "plan_invalidated") {
    if (item.data.value("plan", "") == s.plan) s.reason = item.data.value("reason", "");
  } else if (item.type == "plan_failed" || item.type == "replan_failed") {
    s.replanFailed = true;
  } else if (item.type == "execution_stalled") {
    // No executable plan for now (the Service says so once and waits for the next update).
    s.replanFailed = true;
    s.reason = item.data.value("reason", "");
  }
}

void Executor::refresh(const std::string& id, SessionExec& s) {
  if (!s.log) s.log = service_.events(id);
  auto view = service_.executionView(id, s.plan);
  if (!s.log || !view || view->plan.empty()) return;
  if (!view->options.is_object() || !view->options.value("execute", false)) return;
  bool newPlan = view->plan != s.plan;
  if (newPlan) {
    s.parsed = parseExecPlan(view->result);
    s.plan = view->plan;
    s.reason.clear();
    s.replanFailed = false;
  }
  s.version = view->version;
  s.goal = view->goal;
  s.replaces = view->replaces;
  const ExecPlan& plan = *s.parsed;
  bool allDone = std::all_of(view->done.begin(), view->done.end(), [](bool b) { return b; });
  // Invalid while a new version may come: the Service marks the plan invalid before it queues
  // the replan, so only a replan that failed (or is off) makes execution fail.
  bool replanOn = view->options.value("replan", true);
  ExecState state = allDone                                                 ? ExecState::Completed
                    : !view->invalid                                        ? ExecState::Executing
                    : !view->replanPending && (s.replanFailed || !replanOn) ? ExecState::Failed
                                                                            : ExecState::Invalid;
  PlanVersionInfo info;
  info.session = id;
  info.plan = s.plan;
  info.goal = s.goal;
  info.replaces = s.replaces;
  info.reason = state == ExecState::Executing || state == ExecState::Completed ? "" : s.reason;
  info.version = s.version;
  info.state = state;
  info.steps = s.parsed;
  for (uint32_t i = 0; i < view->done.size(); ++i)
    if (view->done[i]) info.done.push_back(i);
  info.timestampNs = nowNs();
  if (!s.versionSent || s.lastPlanSent != s.plan || s.lastState != state || s.lastDone != info.done)
    publishVersion(s, info);

  std::set<uint32_t> started;
  for (uint32_t i = 0; i < view->running.size(); ++i)
    if (view->running[i]) started.insert(i);
  // Actions of replaced plans still running: this plan starts from their effects.
  bool hold = !view->carried.empty();
  json heldBy = json::array();
  for (const auto& [plan, action] : view->carried)
    heldBy.push_back({{"plan", plan}, {"action", action}});
  std::set<std::string> agents;
  for (const auto& [agent, stream] : plan.streams) agents.insert(agent);
  for (const auto& [agent, d] : s.lastSent) agents.insert(agent);
  for (const auto& agent : agents) {
    AgentDispatch d = computeDispatch(plan, agent, view->done, started, state, hold);
    d.heldBy = view->carried;
    d.session = id;
    d.plan = s.plan;
    d.version = s.version;
    auto last = s.lastSent.find(agent);
    if (last != s.lastSent.end() && last->second.sameWork(d)) continue;
    d.dispatchSeq = ++s.dispatchSeq;
    d.timestampNs = nowNs();
    json ready = json::array();
    for (uint32_t a : d.ready) {
      const ExecAction& x = plan.actions[a];
      ready.push_back({{"id", a},
                       {"name", x.name},
                       {"args", x.args},
                       {"agents", x.agents},
                       {"actor", !x.agents.empty() && x.agents[0] == agent}});
    }
    s.log->publish("dispatch", {{"agent", agent},
                                {"plan", d.plan},
                                {"version", d.version},
                                {"state", execStateName(state)},
                                {"ready", ready},
                                {"running", d.running},
                                {"remaining", d.remaining},
                                {"waiting_for", heldBy},
                                {"dispatch_seq", d.dispatchSeq}});
    for (ExecutionSink* sink : sinks_) sink->dispatch(info, d);
    s.lastSent[agent] = std::move(d);
  }
  if (tracing_ && newPlan) traceDispatched(id);
}

void Executor::publishVersion(SessionExec& s, const PlanVersionInfo& info) {
  s.versionSent = true;
  s.lastPlanSent = info.plan;
  s.lastState = info.state;
  s.lastDone = info.done;
  s.log->publish("execution", {{"plan", info.plan},
                               {"version", info.version},
                               {"state", execStateName(info.state)},
                               {"reason", info.reason},
                               {"replaces", info.replaces},
                               {"actions", info.steps->actions.size()},
                               {"done", info.done}});
  for (ExecutionSink* sink : sinks_) sink->planVersion(info);
}

}  // namespace hatp::dds
