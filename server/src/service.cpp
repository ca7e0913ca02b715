#include "hatp/server/service.hpp"

#include <spdlog/spdlog.h>

#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <chrono>
#include <set>
#include <tuple>

#include "hatp/beliefs/extension.hpp"
#include "hatp/eval.hpp"
#include "hatp/gtp/scene.hpp"
#include "hatp/hddl.hpp"
#include "hatp/json_text.hpp"
#include "hatp/plan_io.hpp"
#include "hatp/planning.hpp"
#include "hatp/server/json_body.hpp"
#include "hatp/server/session_geometry.hpp"
#include "hatp/server/validation.hpp"
#include "hatp/social_rules.hpp"
#include "hatp/streams.hpp"
#include "hatp/verify.hpp"

namespace hatp::server {

using nlohmann::json;

namespace {

// Automatic replans of a session allowed per applied update (or plan request): the first one,
// and two more when the world changes while they run. Beyond it the session is stalled until
// the next update (issue 18: a plan the check refused was replanned thousands of times a
// second).
constexpr int kReplansPerUpdate = 3;

// What a plan was made with decides what the live check replays: a belief-blind plan never
// modelled the agents' beliefs, so they do not invalidate it (docs/api.md, "Replanning").
bool beliefAware(const json& options) {
  return options.is_object() && options.value("belief_aware", false);
}

int64_t nowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

Response errorResponse(int status, const std::string& code, const std::string& message,
                       json details = json::object()) {
  Response r;
  r.status = status;
  r.body = {{"error", {{"code", code}, {"message", message}, {"details", std::move(details)}}}};
  return r;
}

Response ok(json body, int status = 200) {
  Response r;
  r.status = status;
  r.body = std::move(body);
  return r;
}

json diagnosticsJson(const std::vector<Diagnostic>& ds) {
  json out = json::array();
  for (const auto& d : ds)
    out.push_back({{"severity", d.severity == Severity::Error ? "error" : "warning"},
                   {"file", d.file},
                   {"line", d.line},
                   {"column", d.column},
                   {"message", d.message},
                   {"text", d.format()}});
  return out;
}

Response invalidBody(const SchemaViolation& v) {
  return errorResponse(400, "invalid_request",
                       "request body does not match its schema at '" +
                           (v.path.empty() ? std::string("/") : v.path) + "': " + v.message,
                       {{"path", v.path.empty() ? "/" : v.path}, {"expected", v.message}});
}

// Parses a JSON value for an attribute of the model. Returns false with a message.
bool parseAttrValue(const Model& m, ValueType type, const json& j, Value& out, std::string& why) {
  if (j.is_null()) {
    out = kNull;
    return true;
  }
  switch (type.kind) {
    case BaseKind::Int: {
      // 64-bit signed, without its least value (the language's NULL); 18446744073709551615
      // would otherwise wrap to -1.
      const char* range =
          "an integer from -9223372036854775807 to 9223372036854775807 (out of range)";
      if (!j.is_number_integer()) return why = "an integer", false;
      if (j.is_number_unsigned() &&
          j.get<uint64_t>() > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()))
        return why = range, false;
      out = j.get<int64_t>();
      if (out == kNull) return why = range, false;
      return true;
    }
    case BaseKind::Bool:
      if (!j.is_boolean()) return why = "true or false", false;
      out = j.get<bool>();
      return true;
    case BaseKind::String: {
      if (!j.is_string()) return why = "a string", false;
      SymbolId s = m.findSymbol(j.get<std::string>());
      if (s == kNone)
        return why = "a string the domain or state uses (new strings need a new session)", false;
      out = s;
      return true;
    }
    case BaseKind::Entity: {
      if (!j.is_string()) return why = "an entity name", false;
      EntityId e = m.findEntity(j.get<std::string>());
      if (e == kNone || (type.entityType != kNone && !m.isInstance(e, type.entityType)))
        return why = "an entity of type " + m.types[type.entityType].name, false;
      out = e;
      return true;
    }
    default:
      return why = "a value", false;
  }
}

json stateJson(const Model& m, const State& s) {
  json entities = json::object();
  for (EntityId e = 0; e < m.entities.size(); ++e) {
    json attrs = json::object();
    // "@type" cannot clash with an attribute name (DWR's agents have an attribute "type").
    attrs["@type"] = m.types[m.entities[e].type].name;
    for (AttrId a = 0; a < m.attributes.size(); ++a) {
      const AttributeInfo& info = m.attributes[a];
      if (!m.isInstance(e, info.owner)) continue;
      if (info.isSet) {
        json items = json::array();
        for (Value v : s.set(a, e)) items.push_back(valueToJson(m, info.valueType, v));
        attrs[info.name] = items;
      } else {
        attrs[info.name] = valueToJson(m, info.valueType, s.atom(a, e));
      }
    }
    entities[m.entities[e].name] = attrs;
  }
  return entities;
}

// Where `belief` differs from `world`; unknown beliefs have "known": false.
json divergences(const Model& m, const State& world, const State& belief) {
  json out = json::array();
  for (const beliefs::Divergence& d : beliefs::divergences(world, belief))
    out.push_back(beliefs::divergenceJson(m, d, false));
  return out;
}

}  // namespace

// ------------------------------------------------------------------ events

static std::shared_ptr<const std::string> sseFrame(const Event& e) {
  if (e.type == "closed") return std::make_shared<const std::string>("event: closed\ndata: {}\n\n");
  return std::make_shared<const std::string>("id: " + std::to_string(e.id) + "\nevent: " + e.type +
                                             "\ndata: " + e.data.dump() + "\n\n");
}

uint64_t EventLog::publish(std::string type, json data) {
  std::vector<std::shared_ptr<const std::function<void(const Event&)>>> targets;
  Event ev;
  // Numbered and delivered under one lock, so every listener receives the events in id order
  // even when threads publish at once (the executor's and the workers' events crossed; a
  // client resuming with Last-Event-ID could then skip one). Recursive: a listener may publish.
  std::lock_guard delivering(deliverMutex_);
  {
    std::lock_guard lock(mutex_);
    if (closed_) return 0;
    ev = Event{nextId_++, std::move(type), std::move(data), nullptr};
    ev.sse = sseFrame(ev);
    events_.push_back(ev);
    while (events_.size() > keep_) events_.pop_front();
    for (auto& [k, l] : listeners_) targets.push_back(l);
  }
  for (auto& l : targets) (*l)(ev);
  return ev.id;
}

uint64_t EventLog::subscribe(uint64_t afterId, std::function<void(const Event&)> listener,
                             std::vector<Event>& backlog) {
  std::lock_guard lock(mutex_);
  for (const auto& e : events_)
    if (e.id > afterId) backlog.push_back(e);
  if (closed_) {
    backlog.push_back({nextId_, "closed", json::object(), nullptr});
    backlog.back().sse = sseFrame(backlog.back());
    return 0;
  }
  uint64_t token = nextToken_++;
  listeners_[token] =
      std::make_shared<const std::function<void(const Event&)>>(std::move(listener));
  return token;
}

void EventLog::unsubscribe(uint64_t token) {
  std::lock_guard lock(mutex_);
  listeners_.erase(token);
}

void EventLog::close() {
  std::vector<std::shared_ptr<const std::function<void(const Event&)>>> targets;
  Event ev;
  {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    closed_ = true;
    ev = {nextId_++, "closed", json::object(), nullptr};
    ev.sse = sseFrame(ev);
    for (auto& [k, l] : listeners_) targets.push_back(l);
    listeners_.clear();
  }
  for (auto& l : targets) (*l)(ev);
}

// ------------------------------------------------------------------ state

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

Service::Service(boost::asio::io_context& io, std::unique_ptr<Store> store, ServiceConfig config,
                 FunctionRegistry registry)
    : io_(io),
      store_(std::move(store)),
      config_(std::move(config)),
      registry_(std::move(registry)) {
  SessionGeometry::addSymbolicFunctions(registry_);  // GTP domains compile without a scene
  started_ = std::chrono::steady_clock::now();
  for (size_t i = 0; i < std::max<size_t>(1, config_.workers); ++i)
    workers_.emplace_back([this] { workerLoop(); });
}

Service::~Service() {
  shutdown();
}

void Service::shutdown() {
  {
    std::lock_guard lock(queueMutex_);
    if (stopping_ && workers_.empty()) return;
    stopping_ = true;
  }
  {
    std::lock_guard lock(mutex_);
    for (auto& [id, job] : jobs_) job->cancel = true;
  }
  queueCv_.notify_all();
  for (auto& t : workers_)
    if (t.joinable()) t.join();
  workers_.clear();
  // Jobs still queued never ran: record them as cancelled.
  std::deque<std::shared_ptr<Job>> left;
  {
    std::lock_guard lock(queueMutex_);
    left.swap(queue_);
  }
  for (auto& job : left) {
    {
      std::lock_guard lock(mutex_);
      job->result = {{"status", "cancelled"}, {"reason", "server shutting down"}};
    }
    finishJob(job, "cancelled");
  }
}

size_t Service::queuedJobs() const {
  std::lock_guard lock(const_cast<std::mutex&>(queueMutex_));
  return queue_.size();
}

std::string Service::newId(char prefix) {
  std::lock_guard lock(mutex_);
  if (nextId_ >= idCeiling_) {
    // Reserve a block before handing out its first id, so that no id is given twice across
    // restarts (one store write per block, not per id).
    constexpr uint64_t kIdBlock = 64;
    try {
      store_->raiseIdCeiling(nextId_ + kIdBlock);
      idCeiling_ = nextId_ + kIdBlock;
    } catch (const StoreError& e) {
      spdlog::error("reserving ids: {}", e.what());  // ids stay unique while the process lives
    }
  }
  return std::string(1, prefix) + std::to_string(nextId_++);
}

// In time that does not depend on where the first difference is: an early exit would let a
// client find the token byte by byte from the answer times.
static bool constantTimeEqual(std::string_view a, std::string_view b) {
  unsigned diff = a.size() != b.size();
  for (size_t i = 0, n = std::max(a.size(), b.size()); i < n; ++i)
    diff |= static_cast<unsigned char>(i < a.size() ? a[i] : 0) ^
            static_cast<unsigned char>(i < b.size() ? b[i] : 0);
  return diff == 0;
}

bool Service::authorized(const Request& r) const {
  if (config_.authToken.empty()) return true;
  return constantTimeEqual(r.authorization, "Bearer " + config_.authToken);
}

// ------------------------------------------------------------------ recovery

static uint64_t idNumber(const std::string& id) {
  if (id.size() < 2) return 0;
  try {
    return std::stoull(id.substr(1));
  } catch (...) {
    return 0;
  }
}

void Service::recover() {
  uint64_t maxId = 0;
  std::vector<std::shared_ptr<Session>> executed;  // sessions executing a plan
  for (const auto& d : store_->domains()) {
    Response err;
    auto dom = compileDomain(d.id, d.name, d.source, &err);
    if (!dom) {
      spdlog::warn("recover: domain {} no longer compiles, skipped", d.id);
      continue;
    }
    dom->createdMs = d.createdMs;
    std::lock_guard lock(mutex_);
    domains_[d.id] = dom;
    maxId = std::max(maxId, idNumber(d.id));
  }
  for (const auto& stored : store_->sessions()) {
    Response err;
    auto s = buildSession(stored, &err);
    maxId = std::max(maxId, idNumber(stored.id));
    if (!s) {
      spdlog::warn("recover: session {} cannot be rebuilt: {}", stored.id, err.body.dump());
      continue;
    }
    // The plans first, so that action statuses in the journal find their plan.
    std::vector<StoredPlan> plans = store_->plans(stored.id);
    {
      std::lock_guard lock(mutex_);
      for (const auto& p : plans) {
        auto job = std::make_shared<Job>();
        job->id = p.id;
        job->sessionId = p.sessionId;
        job->model = s->model;
        job->goalText = p.record.value("goal", "");
        job->options = p.record.value("options", json::object());
        job->version = p.record.value("version", 0);
        job->status = p.record.value("status", "failed");
        job->result = p.record.value("result", json());
        job->replaces = p.record.value("replaces", "");
        job->refused = p.record.value("refused", "");
        job->createdMs = p.record.value("created_ms", int64_t(0));
        if (!job->finished()) {
          job->status = "cancelled";
          job->result = {{"status", "cancelled"}, {"reason", "interrupted by a server restart"}};
        }
        jobs_[p.id] = job;
        maxId = std::max(maxId, idNumber(p.id));
        // The newest plan the check accepted is the one executed (as before the restart).
        if (job->status == "succeeded" && job->refused.empty() && job->version >= s->version) {
          s->currentPlan = job->id;
          s->goalText = job->goalText;
          s->planOptions = job->options;
          s->done.assign(job->result.value("actions", json::array()).size(), false);
          s->invalid = false;
        }
        s->version = std::max(s->version, job->version);
      }
    }
    for (const auto& u : store_->updates(stored.id, 0)) {
      std::lock_guard lock(s->mutex);
      if (auto e = applyUpdate(*s, u.body, true, nullptr))
        spdlog::warn("recover: session {} update {} no longer applies: {}", stored.id, u.seq,
                     e->body.dump());
      s->world->commit();
      for (auto& [a, b] : s->beliefs) b->commit();
      s->lastSeq = std::max(s->lastSeq, u.seq);
      if (u.body.value("source_seq", int64_t(0)) > 0) {
        int64_t& last = s->sourceSeqs[u.body.value("source", "")];
        last = std::max(last, u.body["source_seq"].get<int64_t>());
      }
    }
    // Execution state (rebuilt by the replay: which actions started, succeeded, failed). A
    // failure in the current plan means its replacement was never made: the plan is invalid.
    if (auto r = s->runs.find(s->currentPlan); r != s->runs.end())
      for (const auto& [action, run] : r->second)
        if (run == Session::Run::Failed) s->invalid = true;
    if (s->planOptions.is_object() && s->planOptions.value("execute", false)) executed.push_back(s);
    std::lock_guard lock(mutex_);
    sessions_[stored.id] = s;
  }
  for (const auto& p : store_->plans("")) maxId = std::max(maxId, idNumber(p.id));
  {
    std::lock_guard lock(mutex_);
    nextId_ = std::max({nextId_, maxId + 1, store_->idCeiling()});
    spdlog::info("recovered {} domains, {} sessions, {} plans", domains_.size(), sessions_.size(),
                 jobs_.size());
  }
  // Plans in execution are checked against the recovered world (a replan interrupted by the
  // restart is made again).
  for (const auto& s : executed) checkPlanStillValid(s, "an action failed before the restart");
}

void Service::ensureDefault(const std::string& name, const std::string& domain,
                            const std::string& state, const std::string& sessionName) {
  {
    std::lock_guard lock(mutex_);
    for (auto& [id, d] : domains_)
      if (d->name == name) return;
  }
  Response r = postDomain({{"name", name}, {"source", domain}});
  if (r.status != 201) {
    spdlog::error("default domain {} does not compile: {}", name, r.body.dump());
    return;
  }
  Response s = postSession({{"domain", r.body["id"]}, {"name", sessionName}, {"state", state}});
  if (s.status != 201) spdlog::error("default session {} failed: {}", sessionName, s.body.dump());
}

// ------------------------------------------------------------------ routing

static std::vector<std::string> splitPath(const std::string& path) {
  std::vector<std::string> parts;
  size_t i = 0;
  while (i < path.size()) {
    while (i < path.size() && path[i] == '/') ++i;
    size_t j = path.find('/', i);
    if (j == std::string::npos) j = path.size();
    if (j > i) parts.push_back(path.substr(i, j - i));
    i = j;
  }
  return parts;
}

void Service::handle(const Request& req, std::function<void(Response)> done) {
  auto parts = splitPath(req.path);
  auto notFound = [&] {
    done(errorResponse(404, "not_found", "no route " + req.method + " " + req.path));
  };
  if (parts.size() < 2 || parts[0] != "v1") return notFound();
  const std::string& head = parts[1];
  if (head == "health" && parts.size() == 2 && req.method == "GET") return done(health());
  if (!authorized(req))
    return done(errorResponse(401, "unauthorized", "missing or wrong bearer token"));
  if (head == "version" && parts.size() == 2 && req.method == "GET")
    return done(ok({{"name", "hatpd"}, {"version", "0.1.0"}, {"api", "v1"}}));

  json body;
  bool needsBody = req.method == "POST";
  if (needsBody) {
    JsonBodyError why;
    auto parsed = parseJsonBody(req.body, &why);
    if (!parsed) {
      std::string message = "request body is not valid JSON: ";
      message += why.message;
      message += " (at byte " + std::to_string(why.offset) + ")";
      return done(
          errorResponse(400, "invalid_json", message, {{"path", "/"}, {"offset", why.offset}}));
    }
    body = std::move(*parsed);
  }
  auto validated = [&](const char* schema) -> bool {
    if (auto v = validateRequest(schema, body)) {
      done(invalidBody(*v));
      return false;
    }
    return true;
  };
  const std::string& m = req.method;
  size_t n = parts.size();
  if (head == "domains") {
    if (n == 2 && m == "POST") return validated("domain_request") ? done(postDomain(body)) : void();
    if (n == 2 && m == "GET") return done(listDomains());
    if (n == 3 && m == "GET") return done(getDomain(parts[2]));
    if (n == 3 && m == "DELETE") return done(deleteDomain(parts[2]));
  } else if (head == "sessions") {
    if (n == 2 && m == "POST")
      return validated("session_request") ? done(postSession(body)) : void();
    if (n == 2 && m == "GET") return done(listSessions());
    if (n == 3 && m == "GET") return done(getSession(parts[2]));
    if (n == 3 && m == "DELETE") return done(deleteSession(parts[2]));
    if (n == 5 && m == "GET" && parts[3] == "beliefs") return done(getBeliefs(parts[2], parts[4]));
    if (n == 4 && m == "GET" && parts[3] == "divergences") return done(getDivergences(parts[2]));
    if (n == 4 && m == "POST" && parts[3] == "updates")
      return validated("update_request") ? done(postUpdate(parts[2], body)) : void();
    if (n == 4 && m == "POST" && parts[3] == "plans")
      return validated("plan_request") ? postPlan(parts[2], body, done) : void();
    if (n == 4 && m == "POST" && parts[3] == "execute") {  // a plan request in execute mode
      if (!validated("plan_request")) return;
      body["options"]["execute"] = true;
      return postPlan(parts[2], body, done);
    }
  } else if (head == "plans") {
    if (n == 3 && m == "GET") {
      int64_t wait = 0;
      auto it = req.query.find("wait_ms");
      if (it != req.query.end()) {
        try {
          wait = std::stoll(it->second);
        } catch (...) {
          return done(errorResponse(400, "invalid_query", "wait_ms must be an integer",
                                    {{"path", "?wait_ms"}}));
        }
      }
      return getPlan(parts[2], std::clamp<int64_t>(wait, 0, config_.maxWaitMs), done);
    }
    if (n == 3 && m == "DELETE") return done(deletePlan(parts[2]));
  } else if (head == "plan" && n == 2 && m == "POST") {
    return validated("stateless_plan_request") ? postStatelessPlan(body, done) : void();
  }
  notFound();
}

Response Service::health() const {
  double up = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
  return ok({{"status", "ok"}, {"uptime_s", up}, {"queued_jobs", queuedJobs()}});
}

// ------------------------------------------------------------------ domains

std::shared_ptr<Service::Domain> Service::compileDomain(const std::string& id,
                                                        const std::string& name,
                                                        const std::string& source,
                                                        Response* error) {
  ModelInput in;
  in.domainName = name.empty() ? "domain" : name;
  in.domainText = source;
  std::shared_ptr<const Model> model;
  try {
    model = compileModel(in, registry_);
  } catch (const DiagnosticError& e) {
    *error = errorResponse(400, "invalid_domain", "the domain has errors",
                           {{"diagnostics", diagnosticsJson(e.diagnostics())}});
    return nullptr;
  }
  auto d = std::make_shared<Domain>();
  d->id = id;
  d->name = name;
  d->source = source;
  json actions = json::array(), methods = json::array(), types = json::array();
  for (const auto& a : model->actions) actions.push_back(a.name);
  for (const auto& ct : model->compoundTasks) methods.push_back(ct.name);
  for (const auto& t : model->types) types.push_back(t.name);
  d->summary = {{"types", types},
                {"actions", actions},
                {"tasks", methods},
                {"entities", model->entities.size()},
                {"warnings", diagnosticsJson(model->warnings)}};
  return d;
}

Response Service::postDomain(const json& body) {
  std::string id = newId('d');
  Response err;
  auto d = compileDomain(id, body.value("name", id), body["source"].get<std::string>(), &err);
  if (!d) return err;
  d->createdMs = nowMs();
  try {
    store_->putDomain({d->id, d->name, d->source, d->createdMs});
  } catch (const StoreError& e) {
    return errorResponse(500, "storage_error", e.what());
  }
  std::lock_guard lock(mutex_);
  domains_[id] = d;
  json out = {{"id", id}, {"name", d->name}, {"summary", d->summary}};
  return ok(out, 201);
}

Response Service::listDomains() {
  std::lock_guard lock(mutex_);
  json out = json::array();
  for (auto& [id, d] : domains_) out.push_back({{"id", id}, {"name", d->name}});
  return ok({{"domains", out}});
}

Response Service::getDomain(const std::string& id) {
  std::lock_guard lock(mutex_);
  auto it = domains_.find(id);
  if (it == domains_.end()) return errorResponse(404, "not_found", "no domain " + id);
  const Domain& d = *it->second;
  return ok({{"id", d.id}, {"name", d.name}, {"source", d.source}, {"summary", d.summary}});
}

Response Service::deleteDomain(const std::string& id) {
  std::lock_guard lock(mutex_);
  if (!domains_.count(id)) return errorResponse(404, "not_found", "no domain " + id);
  for (auto& [sid, s] : sessions_)
    if (s->domainId == id)
      return errorResponse(409, "in_use", "domain " + id + " is used by session " + sid,
                           {{"session", sid}});
  try {
    store_->deleteDomain(id);
  } catch (const StoreError& e) {
    return errorResponse(500, "storage_error", e.what());
  }
  domains_.erase(id);
  return ok({{"deleted", id}});
}

// ------------------------------------------------------------------ sessions

// Applies {"entity", "attribute", "value"|"add"|"remove"} to `state`; "" or why not.
static std::string applyChange(const Model& m, State& state, const json& c) {
  std::string entity = c["entity"].get<std::string>(), attr = c["attribute"].get<std::string>();
  EntityId e = m.findEntity(entity);
  if (e == kNone) return "unknown entity '" + entity + "'";
  AttrId a = m.findAttribute(m.entities[e].type, attr);
  if (a == kNone)
    return "type '" + m.types[m.entities[e].type].name + "' has no attribute '" + attr + "'";
  const AttributeInfo& info = m.attributes[a];
  int forms = c.contains("value") + c.contains("add") + c.contains("remove");
  if (forms != 1) return "give exactly one of value, add, remove";
  std::string why;
  Value v;
  if (c.contains("value")) {
    if (info.isSet) {
      if (!c["value"].is_array())
        return "'" + attr + "' is a set: give an array, or use add/remove";
      std::vector<Value> items;
      for (const auto& item : c["value"]) {
        if (!parseAttrValue(m, info.valueType, item, v, why) || v == kNull)
          return "set elements must be " + (why.empty() ? std::string("non-null") : why);
        items.push_back(v);
      }
      for (Value old : std::vector<Value>(state.set(a, e).begin(), state.set(a, e).end()))
        state.erase(a, e, old);
      for (Value item : items) state.insert(a, e, item);
      return "";
    }
    if (!parseAttrValue(m, info.valueType, c["value"], v, why)) return "value must be " + why;
    state.assign(a, e, v);
    return "";
  }
  if (!info.isSet) return "'" + attr + "' is an atom: use value";
  const json& item = c.contains("add") ? c["add"] : c["remove"];
  if (!parseAttrValue(m, info.valueType, item, v, why) || v == kNull)
    return "element must be " + (why.empty() ? std::string("non-null") : why);
  if (c.contains("add"))
    state.insert(a, e, v);
  else
    state.erase(a, e, v);
  return "";
}

std::shared_ptr<Service::Session> Service::buildSession(const StoredSession& stored,
                                                        Response* error) {
  std::shared_ptr<Domain> domain;
  {
    std::lock_guard lock(mutex_);
    auto it = domains_.find(stored.domainId);
    if (it == domains_.end()) {
      *error =
          errorResponse(404, "not_found", "no domain " + stored.domainId, {{"path", "/domain"}});
      return nullptr;
    }
    domain = it->second;
  }
  ModelInput in;
  in.domainName = domain->name;
  in.domainText = domain->source;
  if (stored.spec.contains("state"))
    in.states.push_back({"state", stored.spec["state"].get<std::string>()});
  auto s = std::make_shared<Session>();
  // A scene: its geometric predicates join the registry the session's model is compiled with.
  FunctionRegistry registry = registry_;
  if (stored.spec.contains("scene")) {
    try {
      s->geometry = std::make_shared<SessionGeometry>(stored.spec["scene"]);
    } catch (const gtp::SceneError& e) {
      *error = errorResponse(400, "invalid_scene", e.what(),
                             {{"path", "/scene" + e.path()}, {"expected", e.message()}});
      return nullptr;
    } catch (const std::exception& e) {
      *error = errorResponse(400, "invalid_scene", e.what(), {{"path", "/scene"}});
      return nullptr;
    }
    s->geometry->registerFunctions(registry);
  }
  try {
    s->model = compileModel(in, registry);
  } catch (const DiagnosticError& e) {
    *error = errorResponse(400, "invalid_state", "the state has errors",
                           {{"path", "/state"}, {"diagnostics", diagnosticsJson(e.diagnostics())}});
    return nullptr;
  }
  if (s->geometry) {
    try {
      s->geometry->bind(*s->model);
    } catch (const std::exception& e) {
      *error = errorResponse(400, "invalid_scene", e.what(), {{"path", "/scene"}});
      return nullptr;
    }
  }
  s->id = stored.id;
  s->domainId = stored.domainId;
  s->spec = stored.spec;
  s->name = stored.spec.value("name", stored.id);
  s->createdMs = stored.createdMs;
  s->events = std::make_shared<EventLog>(config_.maxEventsKept);
  s->world = std::make_unique<State>(*s->model);
  const Model& m = *s->model;
  // Every agent has a belief state, equal to the world unless the domain's beliefs blocks or
  // the request say otherwise.
  for (EntityId e = 0; e < m.entities.size(); ++e)
    if (m.isAgent(e)) s->beliefs[e] = std::make_unique<State>(*s->world);
  try {
    auto bm = beliefs::compileBeliefModel(m);
    std::vector<State> initial = beliefs::initialBeliefs(*bm, *s->world);
    for (size_t k = 0; k < initial.size(); ++k) *s->beliefs[bm->agents[k]] = std::move(initial[k]);
  } catch (const DiagnosticError&) {
    // Reported to a belief-aware plan request (400); plain planning ignores the blocks.
  }
  if (stored.spec.contains("agents"))
    for (size_t i = 0; i < stored.spec["agents"].size(); ++i) {
      std::string name = stored.spec["agents"][i].get<std::string>();
      EntityId e = m.findEntity(name);
      if (e == kNone || !m.isAgent(e)) {
        *error =
            errorResponse(400, "invalid_request", "'" + name + "' is not an agent of the state",
                          {{"path", "/agents/" + std::to_string(i)}});
        return nullptr;
      }
    }
  if (stored.spec.contains("beliefs")) {
    for (auto& [agent, changes] : stored.spec["beliefs"].items()) {
      EntityId e = m.findEntity(agent);
      if (e == kNone || !m.isAgent(e)) {
        *error = errorResponse(400, "invalid_request", "'" + agent + "' is not an agent",
                               {{"path", "/beliefs/" + agent}});
        return nullptr;
      }
      for (size_t i = 0; i < changes.size(); ++i) {
        std::string why = applyChange(m, *s->beliefs[e], changes[i]);
        if (!why.empty()) {
          *error = errorResponse(400, "invalid_request", why,
                                 {{"path", "/beliefs/" + agent + "/" + std::to_string(i)}});
          return nullptr;
        }
      }
      s->beliefs[e]->commit();
    }
  }
  return s;
}

Response Service::postSession(const json& body) {
  StoredSession stored;
  stored.id = newId('s');
  stored.domainId = body["domain"].get<std::string>();
  stored.spec = body;
  stored.createdMs = nowMs();
  Response err;
  auto s = buildSession(stored, &err);
  if (!s) return err;
  try {
    store_->putSession(stored);
  } catch (const StoreError& e) {
    return errorResponse(500, "storage_error", e.what());
  }
  std::function<void(const std::string&, std::shared_ptr<EventLog>)> watcher;
  {
    std::lock_guard lock(mutex_);
    sessions_[s->id] = s;
    watcher = sessionWatcher_;
  }
  if (watcher) watcher(s->id, s->events);
  return ok({{"id", s->id},
             {"name", s->name},
             {"domain", s->domainId},
             {"entities", s->model->entities.size()}},
            201);
}

Response Service::listSessions() {
  std::lock_guard lock(mutex_);
  json out = json::array();
  for (auto& [id, s] : sessions_)
    out.push_back({{"id", id}, {"name", s->name}, {"domain", s->domainId}});
  return ok({{"sessions", out}});
}

template <class T>
static std::shared_ptr<T> findIn(std::map<std::string, std::shared_ptr<T>>& m,
                                 const std::string& id) {
  auto it = m.find(id);
  return it == m.end() ? nullptr : it->second;
}

Response Service::getSession(const std::string& id) {
  std::shared_ptr<Session> s;
  {
    std::lock_guard lock(mutex_);
    s = findIn(sessions_, id);
  }
  if (!s) return errorResponse(404, "not_found", "no session " + id);
  std::lock_guard lock(s->mutex);
  json plan = nullptr;
  if (!s->currentPlan.empty()) {
    size_t doneCount = std::count(s->done.begin(), s->done.end(), true);
    plan = {{"id", s->currentPlan},      {"version", s->version},     {"goal", s->goalText},
            {"actions_done", doneCount}, {"actions", s->done.size()}, {"invalid", s->invalid}};
  }
  return ok({{"id", s->id},
             {"name", s->name},
             {"domain", s->domainId},
             {"seq", s->lastSeq},
             {"world", stateJson(*s->model, *s->world)},
             {"scene", s->geometry ? s->geometry->stateJson() : json(nullptr)},
             {"current_plan", plan},
             {"stalled", s->stalled.empty() ? json(nullptr) : json(s->stalled)}});
}

Response Service::deleteSession(const std::string& id) {
  std::shared_ptr<Session> s;
  {
    std::lock_guard lock(mutex_);
    s = findIn(sessions_, id);
    if (!s) return errorResponse(404, "not_found", "no session " + id);
    for (auto& [jid, job] : jobs_)
      if (job->sessionId == id) job->cancel = true;
  }
  try {
    store_->deleteSession(id);
  } catch (const StoreError& e) {
    return errorResponse(500, "storage_error", e.what());
  }
  {
    std::lock_guard lock(mutex_);
    sessions_.erase(id);
    for (auto it = jobs_.begin(); it != jobs_.end();)
      it = it->second->sessionId == id && it->second->finished() ? jobs_.erase(it) : std::next(it);
  }
  s->events->close();
  return ok({{"deleted", id}});
}

Response Service::getBeliefs(const std::string& id, const std::string& agent) {
  std::shared_ptr<Session> s;
  {
    std::lock_guard lock(mutex_);
    s = findIn(sessions_, id);
  }
  if (!s) return errorResponse(404, "not_found", "no session " + id);
  EntityId e = s->model->findEntity(agent);
  std::lock_guard lock(s->mutex);
  auto it = s->beliefs.find(e);
  if (e == kNone || it == s->beliefs.end())
    return errorResponse(404, "not_found", "no agent " + agent + " in session " + id);
  return ok({{"session", id},
             {"agent", agent},
             {"beliefs", stateJson(*s->model, *it->second)},
             {"divergences", divergences(*s->model, *s->world, *it->second)}});
}

// The action of a plan result (`{"name", "args"}`): its schema and frame. False when the
// model has no such action.
static bool planActionFrame(const Model& m, const json& a, uint32_t& id,
                            std::vector<Value>& frame) {
  id = a.contains("name") && a["name"].is_string() ? m.findAction(a["name"].get<std::string>())
                                                   : kNone;
  if (id == kNone) return false;
  const ActionSchema& schema = m.actions[id];
  frame.assign(std::max<size_t>(schema.frameSize, schema.params.size()), kNull);
  if (!a.contains("args") || !a["args"].is_array()) return true;
  const json& args = a["args"];
  for (size_t k = 0; k < schema.params.size() && k < args.size(); ++k) {
    std::string ignored;
    parseAttrValue(m, schema.params[k].type, args[k], frame[k], ignored);
  }
  return true;
}

// The session's plan from its first action not done yet on (nullopt without a current plan);
// `firstIndex` gets the plan index of its first action.
static std::optional<Plan> remainingPlan(const Model& m, const json& actions,
                                         const std::vector<bool>& done, size_t& firstIndex) {
  Plan plan;
  firstIndex = 0;
  while (firstIndex < actions.size() && firstIndex < done.size() && done[firstIndex]) ++firstIndex;
  std::vector<Value> frame;
  for (size_t i = firstIndex; i < actions.size(); ++i) {
    PlanAction pa;
    if (!planActionFrame(m, actions[i], pa.action, frame)) return std::nullopt;
    pa.args.assign(frame.begin(), frame.begin() + m.actions[pa.action].params.size());
    plan.actions.push_back(std::move(pa));
  }
  return plan;
}

// Each agent's divergences from the world. With a current plan and an observability block,
// each says whether it matters: a remaining action of that agent's relies on the fact while
// the belief is wrong (`needed_by`: that action's index in the plan).
Response Service::getDivergences(const std::string& id) {
  std::shared_ptr<Session> s;
  {
    std::lock_guard lock(mutex_);
    s = findIn(sessions_, id);
  }
  if (!s) return errorResponse(404, "not_found", "no session " + id);
  std::shared_ptr<Job> current;
  std::lock_guard lock(s->mutex);
  if (!s->currentPlan.empty()) {
    std::lock_guard l2(mutex_);
    if (auto it = jobs_.find(s->currentPlan); it != jobs_.end()) current = it->second;
  }
  const Model& m = *s->model;
  const beliefs::BeliefModel* bm = s->observed();  // null without an observability block
  // Per tracked agent, the divergences of the plan's first remaining step.
  std::map<EntityId, std::vector<beliefs::Divergence>> judged;
  size_t first = 0;
  if (bm && current && current->result.contains("actions")) {
    if (auto plan = remainingPlan(m, current->result["actions"], s->done, first)) {
      std::vector<State> given;
      for (EntityId a : bm->agents)
        given.push_back(s->beliefs.count(a) ? *s->beliefs.at(a) : *s->world);
      try {
        beliefs::BeliefReport report = beliefs::analysePlanBeliefs(*bm, *s->world, given, *plan);
        for (size_t k = 0; k < bm->agents.size(); ++k) judged[bm->agents[k]] = report.steps[0][k];
      } catch (const EvalError&) {
        // The rest of the plan no longer runs in this world: the divergences alone.
      }
    }
  }
  json out = json::object();
  for (auto& [agent, belief] : s->beliefs) {
    json list = json::array();
    if (auto it = judged.find(agent); it != judged.end()) {
      for (beliefs::Divergence d : it->second) {
        if (d.neededBy >= 0) d.neededBy += static_cast<int64_t>(first);
        if (d.syncedBy >= 0) d.syncedBy += static_cast<int64_t>(first);
        list.push_back(beliefs::divergenceJson(m, d, true));
      }
    } else {
      list = divergences(m, *s->world, *belief);
    }
    if (!list.empty()) out[m.entities[agent].name] = std::move(list);
  }
  json body = {{"session", id}, {"divergences", std::move(out)}};
  if (current) body["plan"] = current->id;
  return ok(std::move(body));
}

// ------------------------------------------------------------------ updates

// An executed action's effects on `world` and `beliefs`: the agents the observability rules
// `bm` track learn what they observe of it (beliefs/, docs/beliefs.md); every other agent
// observes all its effects. Throws EvalError.
static void applyExecuted(const Model& m, const beliefs::BeliefModel* bm, State& world,
                          const std::map<EntityId, State*>& beliefs, uint32_t id,
                          const std::vector<Value>& frame) {
  const ActionSchema& schema = m.actions[id];
  std::map<EntityId, State*> tracked;
  if (bm)
    for (auto& [agent, belief] : beliefs)
      if (bm->tracked(agent) >= 0) tracked[agent] = belief;
  if (tracked.empty()) {
    std::vector<Value> f = frame;
    Evaluator ev(m, world);
    ev.applyEffects(schema.effectsBegin, schema.effectsEnd, f.data());
  } else {
    std::vector<Value> args(frame.begin(), frame.begin() + schema.params.size());
    beliefs::applyObserved(*bm, world, tracked, id, args);
  }
  for (auto& [agent, belief] : beliefs) {
    if (tracked.count(agent)) continue;
    std::vector<Value> f = frame;
    Evaluator bev(m, *belief);
    bev.applyEffects(schema.effectsBegin, schema.effectsEnd, f.data());
  }
}

void Service::assumeRunning(Session& s, State& world, const std::map<EntityId, State*>& beliefs,
                            bool current) {
  const Model& m = *s.model;
  for (const auto& [planId, index] : s.running) {
    if (!current && planId == s.currentPlan) continue;
    std::shared_ptr<Job> job;
    {
      std::lock_guard lock(mutex_);
      job = findIn(jobs_, planId);
    }
    if (!job || !job->finished() || !job->result.contains("actions")) continue;
    const json& actions = job->result["actions"];
    uint32_t id;
    std::vector<Value> frame;
    if (index < actions.size() && planActionFrame(m, actions[index], id, frame))
      applyExecuted(m, s.observed(), world, beliefs, id, frame);
  }
}

std::optional<Response> Service::applyUpdate(Session& s, const json& body, bool replaying,
                                             json* summary) {
  const Model& m = *s.model;
  std::vector<size_t> marks;
  size_t worldMark = s.world->mark();
  for (auto& [a, b] : s.beliefs) marks.push_back(b->mark());
  const size_t geometryMark = s.geometry ? s.geometry->mark() : 0;
  auto rollback = [&] {
    s.world->undoTo(worldMark);
    if (s.geometry) s.geometry->rollback(geometryMark);
    size_t i = 0;
    for (auto& [a, b] : s.beliefs) b->undoTo(marks[i++]);
  };
  auto fail = [&](const std::string& path, const std::string& why) {
    rollback();
    return errorResponse(400, "invalid_update", why + " (at " + path + ")",
                         {{"path", path}, {"expected", why}});
  };
  int changes = 0;
  if (body.contains("changes")) {
    for (size_t i = 0; i < body["changes"].size(); ++i) {
      const json& c = body["changes"][i];
      std::string path = "/changes/" + std::to_string(i);
      std::string why = applyChange(m, *s.world, c);
      if (!why.empty()) return fail(path, why);
      std::set<EntityId> observers;
      if (c.contains("observed_by")) {
        for (size_t k = 0; k < c["observed_by"].size(); ++k) {
          EntityId e = m.findEntity(c["observed_by"][k].get<std::string>());
          if (e == kNone || !s.beliefs.count(e))
            return fail(path + "/observed_by/" + std::to_string(k), "an agent name");
          observers.insert(e);
        }
        // In a domain with an observability block, `observed_by` speaks of the agents it
        // tracks: the others (a robot, say) are modelled as seeing the world, so they follow
        // every change (docs/beliefs.md, "Untracked agents").
        if (const beliefs::BeliefModel* bm = s.observed())
          for (auto& [a, b] : s.beliefs)
            if (bm->tracked(a) < 0) observers.insert(a);
      } else {
        for (auto& [a, b] : s.beliefs) observers.insert(a);
      }
      for (EntityId o : observers) applyChange(m, *s.beliefs[o], c);
      ++changes;
    }
  }
  if (body.contains("observations")) {
    for (size_t i = 0; i < body["observations"].size(); ++i) {
      const json& o = body["observations"][i];
      std::string path = "/observations/" + std::to_string(i);
      EntityId agent = m.findEntity(o["agent"].get<std::string>());
      if (agent == kNone || !s.beliefs.count(agent)) return fail(path + "/agent", "an agent name");
      json change = o;
      change.erase("agent");
      std::string why = applyChange(m, *s.beliefs[agent], change);
      if (!why.empty()) return fail(path, why);
      ++changes;
    }
  }
  // Scene changes (the session's geometric world).
  json sceneInfo = nullptr;
  if (body.contains("scene")) {
    if (!s.geometry) return fail("/scene", "a session created with a scene");
    try {
      sceneInfo = s.geometry->applyScene(body["scene"]);
    } catch (const gtp::SceneError& e) {
      return fail("/scene" + e.path(), e.message());
    }
  }
  json statusInfo = nullptr, statusGeometry = nullptr;
  if (body.contains("action_status")) {
    const json& st = body["action_status"];
    std::string planId = st["plan"].get<std::string>();
    size_t index = st["action"].get<size_t>();
    std::string status = st["status"].get<std::string>();
    bool current = planId == s.currentPlan;
    std::shared_ptr<Job> job, currentJob;
    {
      std::lock_guard lock(mutex_);
      job = findIn(jobs_, planId);
      if (!s.currentPlan.empty()) currentJob = findIn(jobs_, s.currentPlan);
    }
    const json empty = json::array();
    const json& actions = job && job->result.contains("actions") ? job->result["actions"] : empty;
    std::optional<Session::Run> known = s.run(planId, index);
    // Reports on the current plan are taken. A plan this session executed before the current
    // one may still have actions running in the world: a `started` one there is carried (the
    // current plan assumes its effects) and its outcome is taken once. Other reports are only
    // journaled. On replay, exactly what was taken live (recorded with the update).
    bool accepted;
    if (replaying) {
      accepted = st.value("_accepted", current);
    } else if (current) {
      accepted = true;
    } else {
      bool earlier = job && currentJob && job->sessionId == s.id && job->status == "succeeded" &&
                     job->version < currentJob->version && index < actions.size();
      accepted = earlier && (status == "started" ? !known : known == Session::Run::Started);
    }
    bool applyEffects = replaying ? st.value("_effects_applied", false)
                                  : accepted && status == "succeeded" &&
                                        st.value("apply_effects", true) &&
                                        (!current || (index < s.done.size() && !s.done[index]));
    if ((current || accepted || applyEffects) && index >= actions.size())
      return fail("/action_status/action", "an action index of plan " + planId);
    if (applyEffects) {
      uint32_t actionId;
      std::vector<Value> frame;
      if (!planActionFrame(m, actions[index], actionId, frame))
        return fail("/action_status", "plan " + planId + " names an unknown action");
      std::map<EntityId, State*> beliefs;
      for (auto& [agent, belief] : s.beliefs) beliefs[agent] = belief.get();
      try {
        applyExecuted(m, s.observed(), *s.world, beliefs, actionId, frame);
      } catch (const EvalError& e) {
        return fail("/action_status", std::string("the action's effects fail: ") + e.what());
      }
      if (s.geometry)  // its geometric effect too (replayed at recovery as well)
        statusGeometry = s.geometry->applyExecuted(
            m, actionId,
            std::vector<Value>(frame.begin(), frame.begin() + m.actions[actionId].params.size()),
            actions[index]);
    }
    if (accepted) {
      if (status != "started")
        s.setRun(planId, index,
                 status == "succeeded" ? Session::Run::Succeeded : Session::Run::Failed,
                 !replaying);
      else if (!known)
        s.setRun(planId, index, Session::Run::Started, !replaying);
    }
    statusInfo = {
        {"plan", planId}, {"action", index}, {"status", status}, {"effects_applied", applyEffects}};
    if (!statusGeometry.is_null()) statusInfo["geometry"] = statusGeometry;
    if (!accepted) {
      statusInfo["ignored"] = "not the current plan";
    } else {
      if (!current) statusInfo["carried"] = true;  // an action of a replaced plan
      if (current && status == "succeeded" && index < s.done.size()) s.done[index] = true;
      if (status == "failed") {
        statusInfo["reason"] = st.value("reason", "");
        // The current plan relies on the action (its own, or assumed done when it was planned).
        if (!replaying && !s.currentPlan.empty()) s.invalid = true;
      }
    }
  }
  if (summary) *summary = {{"changes", changes}, {"action_status", statusInfo}};
  if (summary && !sceneInfo.is_null()) (*summary)["scene"] = sceneInfo;
  s.updateApplied();
  return std::nullopt;
}

Response Service::postUpdate(const std::string& id, const json& body) {
  std::shared_ptr<Session> s;
  {
    std::lock_guard lock(mutex_);
    s = findIn(sessions_, id);
  }
  if (!s) return errorResponse(404, "not_found", "no session " + id);
  json summary;
  int64_t seq;
  bool failedAction = false;
  {
    std::lock_guard lock(s->mutex);
    seq = body.contains("seq") ? body["seq"].get<int64_t>() : s->lastSeq + 1;
    if (seq <= s->lastSeq)
      return ok({{"applied", false},
                 {"seq", seq},
                 {"last_seq", s->lastSeq},
                 {"reason", "duplicate or stale sequence number: already applied or superseded"}});
    // Per-source numbering (the DDS front end): each source's updates apply once, in order.
    std::string source = body.value("source", "");
    int64_t sourceSeq = body.value("source_seq", int64_t(0));
    if (sourceSeq > 0) {
      auto it = s->sourceSeqs.find(source);
      if (it != s->sourceSeqs.end() && sourceSeq <= it->second)
        return ok({{"applied", false},
                   {"source", source},
                   {"source_seq", sourceSeq},
                   {"last_source_seq", it->second},
                   {"reason", "duplicate or stale source_seq: already applied or superseded"}});
    }
    // Apply tentatively (the trails keep the old values), persist, then keep: a failure at
    // either step changes nothing.
    json stored = body;
    stored["seq"] = seq;
    size_t worldMark = s->world->mark();
    std::vector<size_t> beliefMarks;
    for (auto& [a, b] : s->beliefs) beliefMarks.push_back(b->mark());
    const size_t geometryMark = s->geometry ? s->geometry->mark() : 0;
    std::vector<bool> doneBefore = s->done;
    bool invalidBefore = s->invalid;
    s->runUndo.clear();
    if (auto err = applyUpdate(*s, stored, false, &summary)) {
      s->undoRuns();
      return *err;
    }
    if (stored.contains("action_status")) {
      stored["action_status"]["_effects_applied"] = summary["action_status"]["effects_applied"];
      stored["action_status"]["_accepted"] = !summary["action_status"].contains("ignored");
    }
    bool stored_ok = false;
    std::string storeError = "sequence number already stored";
    try {
      stored_ok = store_->appendUpdate({id, seq, stored, nowMs()});
    } catch (const StoreError& e) {
      storeError = e.what();
    }
    if (!stored_ok) {
      s->world->undoTo(worldMark);
      if (s->geometry) s->geometry->rollback(geometryMark);
      size_t i = 0;
      for (auto& [a, b] : s->beliefs) b->undoTo(beliefMarks[i++]);
      s->done = doneBefore;
      s->invalid = invalidBefore;
      s->undoRuns();
      return errorResponse(500, "storage_error", storeError);
    }
    s->runUndo.clear();
    s->world->commit();
    for (auto& [a, b] : s->beliefs) b->commit();
    s->lastSeq = seq;
    if (sourceSeq > 0) s->sourceSeqs[source] = sourceSeq;
    failedAction = summary["action_status"].is_object() &&
                   summary["action_status"].value("status", "") == "failed" &&
                   !summary["action_status"].contains("ignored");
  }
  json event = {{"seq", seq}};
  for (auto& [k, v] : summary.items()) event[k] = v;
  s->events->publish("update_applied", event);
  checkPlanStillValid(s, failedAction ? "an action failed" : "world update");
  json out = {{"applied", true}, {"seq", seq}};
  for (auto& [k, v] : summary.items()) out[k] = v;
  return ok(out);
}

struct Service::Invalidation {
  std::string planId, goalText, why;
  json options;
  int version = 0;
  std::unique_ptr<State> snapshot;  // the world to replan from
  uint64_t snapshotUpdates = 0;     // the session's updatesApplied when it was taken
};

// Replays `actions` (those not `done`) on the session's own world and beliefs, after the
// effects of the running actions of replaced plans (of every plan for a `candidate` that is to
// replace the current one), and undoes it all through their trails (no
// copies: the check runs after every update, thousands per second in a burst). Why the first
// action that does not apply fails, or empty. The semantics are the planner's: the world for
// every plan; with `beliefAware`, the beliefs of the agents the observability block tracks, by
// its rules (an untracked agent, a robot say, is modelled as seeing the world).
std::string Service::replayPlan(Session& s, const json& actions, const std::vector<bool>& done,
                                bool withBeliefs, bool candidate) {
  const Model& m = *s.model;
  std::string why;
  State& world = *s.world;
  std::map<EntityId, State*> all, tracked;
  size_t worldMark = world.mark();
  std::vector<size_t> beliefMarks;
  for (auto& [a, b] : s.beliefs) {
    all[a] = b.get();
    beliefMarks.push_back(b->mark());
  }
  const beliefs::BeliefModel* bm = withBeliefs ? s.observed() : nullptr;
  if (bm)
    for (auto& [agent, belief] : all)
      if (bm->tracked(agent) >= 0) tracked[agent] = belief;
  try {
    assumeRunning(s, world, all, candidate);
  } catch (const EvalError& e) {
    why = std::string("replay error: ") + e.what();
  }
  for (size_t i = 0; i < actions.size() && why.empty(); ++i) {
    if (i < done.size() && done[i]) continue;
    uint32_t actionId;
    std::vector<Value> frame;
    if (!planActionFrame(m, actions[i], actionId, frame)) {
      why = "action " + std::to_string(i) + " is not an action of the domain";
      break;
    }
    const ActionSchema& schema = m.actions[actionId];
    const std::string named = "action " + std::to_string(i) + " (" + schema.name + ")";
    try {
      Evaluator ev(m, world);
      std::vector<Value> f = frame;
      if (!ev.test(schema.precondition, f.data())) {
        why = named + " no longer applicable in the world";
        break;
      }
      if (tracked.empty()) {
        ev.applyEffects(schema.effectsBegin, schema.effectsEnd, f.data());
        continue;
      }
      std::vector<Value> args(frame.begin(), frame.begin() + schema.params.size());
      if (!beliefs::applyObserved(*bm, world, tracked, actionId, args, false)) {
        why = named + " not applicable in the beliefs of " +
              m.entities[frame[schema.agentParams[0]]].name;
        break;
      }
    } catch (const EvalError& e) {
      why = std::string("replay error: ") + e.what();
    }
  }
  world.undoTo(worldMark);
  size_t k = 0;
  for (auto& [a, b] : s.beliefs) b->undoTo(beliefMarks[k++]);
  return why;
}

// The current plan's remaining actions replayed (replayPlan) with the semantics it was made
// with; on the first broken precondition (or a failed action) the plan is invalidated and a
// new version is to be planned from the current world, with the effects of every running
// action assumed.
std::unique_ptr<Service::Invalidation> Service::planCheck(Session& s, const std::string& reason) {
  // While a replacement is being planned, later updates are checked when it arrives.
  if (s.currentPlan.empty() || s.replanPending) return nullptr;
  std::shared_ptr<Job> job;
  {
    std::lock_guard l2(mutex_);
    job = findIn(jobs_, s.currentPlan);
  }
  if (!job || !job->result.contains("actions")) return nullptr;
  std::string why =
      s.invalid ? reason
                : replayPlan(s, job->result["actions"], s.done, beliefAware(s.planOptions), false);
  if (why.empty()) return nullptr;
  s.invalid = true;
  return invalidation(s, s.currentPlan, s.goalText, s.planOptions, why);
}

// What replan() needs: the plan given up, its goal and options, and the world to plan from.
std::unique_ptr<Service::Invalidation> Service::invalidation(Session& s, const std::string& planId,
                                                             const std::string& goalText,
                                                             const json& options,
                                                             const std::string& why) {
  s.replanPending = options.value("replan", true);
  auto inv = std::make_unique<Invalidation>();
  inv->planId = planId;
  inv->goalText = goalText;
  inv->options = options;
  inv->version = s.version;
  inv->why = why;
  // The new version starts where the running actions will have brought the world: they are
  // not planned again, and their outcome is checked against it when it arrives.
  inv->snapshot = std::make_unique<State>(*s.world);
  try {
    assumeRunning(s, *inv->snapshot, {}, true);
  } catch (const EvalError& e) {
    spdlog::warn("session {}: assuming the running actions' effects: {}", s.id, e.what());
  }
  inv->snapshot->commit();
  inv->snapshotUpdates = s.updatesApplied;
  return inv;
}

// Under the session's lock: no executable plan can be published now. True the first time for
// this reason: the caller then says so once, after the lock (publishStall), and the session
// waits for the next update.
bool Service::markStalled(Session& s, const std::string& why) {
  s.replanPending = false;
  if (s.stalled == why) return false;
  s.stalled = why;
  return true;
}

void Service::publishStall(Session& s, const std::string& planId, const std::string& why) {
  s.events->publish("execution_stalled", {{"plan", planId}, {"reason", why}});
}

void Service::replan(const std::shared_ptr<Session>& s, std::unique_ptr<Invalidation> inv) {
  s->events->publish("plan_invalidated",
                     {{"plan", inv->planId}, {"version", inv->version}, {"reason", inv->why}});
  auto notPending = [&] {
    std::lock_guard lock(s->mutex);
    s->replanPending = false;
  };
  if (!inv->options.value("replan", true)) return notPending();
  {
    std::unique_lock lock(s->mutex);
    if (s->replansLeft <= 0) {
      std::string why = "no executable plan after " + std::to_string(kReplansPerUpdate) +
                        " replans since the last update (last: " + inv->why + ")";
      bool say = markStalled(*s, why);
      lock.unlock();
      if (say) publishStall(*s, inv->planId, why);
      return;
    }
    --s->replansLeft;
  }
  Goal goal;
  try {
    goal = compileGoal(*s->model, inv->goalText);
  } catch (const DiagnosticError&) {
    return notPending();
  }
  Response err;
  auto job = submit(s, s->model, std::move(inv->snapshot), std::move(goal), inv->goalText,
                    inv->options, &err, inv->planId, false, inv->snapshotUpdates);
  if (!job) {
    notPending();
    s->events->publish("replan_failed", {{"plan", inv->planId}, {"reason", err.body["error"]}});
  }
}

void Service::checkPlanStillValid(const std::shared_ptr<Session>& s, const std::string& reason) {
  std::unique_ptr<Invalidation> inv;
  {
    std::lock_guard lock(s->mutex);
    inv = planCheck(*s, reason);
  }
  if (inv) replan(s, std::move(inv));
}

// ------------------------------------------------------------------ plans

static SearchOptions searchOptionsFrom(const json& o, const ServiceConfig& cfg) {
  SearchOptions so;
  so.mode = o.value("mode", "optimal") == "first" ? SearchMode::First : SearchMode::Optimal;
  int64_t limit =
      std::min<int64_t>(o.value("time_limit_ms", cfg.defaultTimeLimitMs), cfg.maxTimeLimitMs);
  so.timeLimit = std::chrono::milliseconds(limit);
  if (o.contains("node_limit")) so.nodeLimit = o["node_limit"].get<uint64_t>();
  if (o.contains("depth_limit")) so.depthLimit = o["depth_limit"].get<uint32_t>();
  return so;
}

std::shared_ptr<Service::Job> Service::submit(std::shared_ptr<Session> session,
                                              std::shared_ptr<const Model> model,
                                              std::unique_ptr<State> state, Goal goal,
                                              std::string goalText, const json& options,
                                              Response* error, const std::string& replaces,
                                              bool hddl, uint64_t snapshotUpdates) {
  auto job = std::make_shared<Job>();
  job->hddl = hddl;
  job->replaces = replaces;
  job->id = newId('p');
  job->sessionId = session ? session->id : "";
  job->model = std::move(model);
  job->state = std::move(state);
  job->goal = std::move(goal);
  job->goalText = std::move(goalText);
  job->options = options;
  job->search = searchOptionsFrom(options, config_);
  if (hddl && job->search.mode == SearchMode::First) applyHddlSearchDefaults(job->search);
  job->search.cancel = &job->cancel;
  if (options.contains("social_rules")) {
    const json& rules = options["social_rules"];
    if (session && rules.is_object() && rules.contains("add")) {
      *error = errorResponse(400, "invalid_options",
                             "a session plans with its domain's rules: 'add' is for POST /v1/plan "
                             "(put new rules in the domain's socialRules block)",
                             {{"path", "/options/social_rules/add"}});
      return nullptr;
    }
    try {
      checkSocialRules(*job->model, rules);
    } catch (const std::invalid_argument& e) {
      *error = errorResponse(400, "invalid_options", e.what(), {{"path", "/options/social_rules"}});
      return nullptr;
    }
  }
  if (options.value("geometric", false) && !(session && session->geometry)) {
    *error = errorResponse(400, "invalid_options",
                           "geometric planning needs a session created with a scene",
                           {{"path", "/options/geometric"}});
    return nullptr;
  }
  if (options.value("belief_aware", false)) {
    try {
      job->beliefModel = beliefs::compileBeliefModel(*job->model);
    } catch (const DiagnosticError& e) {
      *error = errorResponse(
          400, "invalid_options", "the domain's observability or beliefs blocks have errors",
          {{"path", "/options/belief_aware"}, {"diagnostics", diagnosticsJson(e.diagnostics())}});
      return nullptr;
    }
    if (!job->beliefModel->declared) {
      *error = errorResponse(400, "invalid_options",
                             "belief-aware planning needs an observability block in the domain",
                             {{"path", "/options/belief_aware"}});
      return nullptr;
    }
    if (session) {
      std::lock_guard sl(session->mutex);
      for (EntityId a : job->beliefModel->agents)
        if (auto it = session->beliefs.find(a); it != session->beliefs.end())
          job->beliefs.emplace(a, *it->second);
    }
  }
  job->createdMs = nowMs();
  {
    std::lock_guard lock(queueMutex_);
    if (stopping_) {
      *error = errorResponse(503, "shutting_down", "the server is shutting down");
      error->headers.push_back({"Retry-After", "5"});
      return nullptr;
    }
    if (queue_.size() >= config_.maxQueuedJobs) {
      *error = errorResponse(503, "queue_full", "too many plan jobs queued; retry later",
                             {{"queued", queue_.size()}});
      error->headers.push_back({"Retry-After", "1"});
      return nullptr;
    }
    if (session) {
      std::lock_guard sl(session->mutex);
      if (session->activeJobs >= static_cast<int>(config_.maxJobsPerSession)) {
        *error =
            errorResponse(429, "too_many_jobs", "this session has too many plan jobs in progress");
        error->headers.push_back({"Retry-After", "1"});
        return nullptr;
      }
      ++session->activeJobs;
      job->version = ++session->version;
      job->sessionUpdates = snapshotUpdates;
    }
    {
      std::lock_guard lock2(mutex_);
      jobs_[job->id] = job;
    }
    // Recorded and announced before a worker can see it, so "plan_queued" comes first and the
    // stored record never goes back from finished to queued.
    if (session) {
      try {
        store_->putPlan({job->id, job->sessionId, jobJson(*job), nowMs()});
      } catch (const StoreError& e) {
        spdlog::error("storing plan {}: {}", job->id, e.what());
      }
      session->events->publish(
          "plan_queued", {{"plan", job->id}, {"version", job->version}, {"goal", job->goalText}});
    }
    queue_.push_back(job);
  }
  queueCv_.notify_one();
  return job;
}

void Service::workerLoop() {
  while (true) {
    std::shared_ptr<Job> job;
    {
      std::unique_lock lock(queueMutex_);
      queueCv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      job = queue_.front();
      queue_.pop_front();
    }
    runJob(job);
  }
}

void Service::runJob(const std::shared_ptr<Job>& job) {
  // A session with a scene searches geometrically, one search at a time: a job that finds
  // its session's geometry busy is parked (still queued) and queued again when it is free.
  std::unique_ptr<SessionGeometry::Search> geometrySearch;
  if (GeometryOptions::from(job->options).enabled && !job->cancel) {
    std::shared_ptr<Session> gs;
    {
      std::lock_guard lock(mutex_);
      gs = findIn(sessions_, job->sessionId);
    }
    if (gs && gs->geometry) {
      geometrySearch = gs->geometry->trySearch(GeometryOptions::from(job->options), [this, job] {
        {
          std::lock_guard lock(queueMutex_);
          queue_.push_front(job);
        }
        queueCv_.notify_one();
      });
      if (!geometrySearch) return;
    }
  }
  std::shared_ptr<Session> session;
  {
    std::lock_guard lock(mutex_);
    if (job->cancel) {
      job->result = {{"status", "cancelled"}};
    } else {
      job->status = "running";
      job->startedMs = nowMs();
    }
    session = findIn(sessions_, job->sessionId);
  }
  std::string status = "cancelled";
  if (job->status == "running") {
    if (session) session->events->publish("progress", {{"plan", job->id}, {"status", "running"}});
    // The search judged by the social rules, then the team's view: one stream per agent,
    // causal links, schedule, per-agent metrics, the rules' scores.
    PlanningRequest request;
    request.search = job->search;
    request.socialRules = job->options.value("social_rules", json());
    std::unique_ptr<beliefs::BeliefExtension> beliefExtension;
    if (job->beliefModel) {
      std::map<EntityId, const State*> given;
      for (const auto& [agent, belief] : job->beliefs) given[agent] = &belief;
      beliefExtension = std::make_unique<beliefs::BeliefExtension>(job->beliefModel, given);
      request.extensions.push_back(beliefExtension.get());
    }
    if (geometrySearch) request.extensions.push_back(geometrySearch->extension());
    // A stateless request only answers with the text: no tree is built and torn down.
    request.textOnly = job->sessionId.empty();
    PlanningOutcome run;
    try {
      run = planForTeam(*job->model, *job->state, job->goal, std::move(request));
    } catch (const std::exception& e) {  // overrides are checked at submission: not expected
      run.result.status = PlanStatus::Error;
      run.result.error = e.what();
      run.json = resultToJson(*job->model, run.result);
    }
    geometrySearch.reset();  // the next job of the session may search
    SearchResult& r = run.result;
    json result;
    std::shared_ptr<const std::string> text;
    if (!run.text.empty()) {  // the goal (and the IPC plan) go into the object's text
      std::string t = std::move(run.text);
      t.pop_back();
      t += ",\"goal\":";
      appendJsonString(t, job->goalText);
      if (job->hddl && r.plan) {
        t += ",\"ipc\":";
        appendJsonString(t, planToIpc(*job->model, *r.plan));
      }
      t += '}';
      text = std::make_shared<const std::string>(std::move(t));
      result = {{"status", statusName(r.status)}};  // all the job record reads of it
    } else {
      result = std::move(run.json);
      result["goal"] = job->goalText;
      if (job->hddl && r.plan) result["ipc"] = planToIpc(*job->model, *r.plan);
      text = std::make_shared<const std::string>(result.dump());
    }
    std::lock_guard lock(mutex_);
    job->result = std::move(result);
    job->resultText = std::move(text);
    if (!(job->cancel && r.status == PlanStatus::Cancelled))
      status = r.plan ? "succeeded" : "failed";
  }
  finishJob(job, status);
}

void Service::finishJob(const std::shared_ptr<Job>& job, const std::string& status) {
  std::vector<std::function<void(Response)>> waiters;
  std::vector<std::function<void()>> resultWaiters;
  std::shared_ptr<Session> session;
  {
    std::lock_guard lock(mutex_);
    session = findIn(sessions_, job->sessionId);
    if (!job->resultText) job->resultText = std::make_shared<const std::string>(job->result.dump());
  }
  // Readers see the job finished only together with the session's bookkeeping: a client that
  // got the finished plan finds it current when it reports the execution of its actions.
  auto markFinished = [&] {
    std::lock_guard lock(mutex_);
    job->status = status;
    job->finishedMs = nowMs();
    waiters.swap(job->waiters);
    resultWaiters.swap(job->resultWaiters);
  };
  bool becameCurrent = false;
  // The invariant of the live loop: a plan becomes the one executed only if the session's own
  // check accepts it now. A plan it refuses is planned again if the world changed while it was
  // planned (within the replan budget), else the session is stalled until the next update.
  std::string refused;
  std::unique_ptr<Invalidation> retry;
  std::string stallToSay;
  if (!session) markFinished();
  if (session) {
    {
      std::lock_guard lock(session->mutex);
      --session->activeJobs;
      if (!job->replaces.empty()) session->replanPending = false;
      // The newest successful version becomes the plan being executed.
      if (status == "succeeded") {
        std::shared_ptr<Job> current;
        {
          std::lock_guard l2(mutex_);
          current = session->currentPlan.empty() ? nullptr : jobs_[session->currentPlan];
        }
        if (!current || current->version < job->version) {
          refused =
              replayPlan(*session, job->result["actions"], {}, beliefAware(job->options), true);
          if (refused.empty()) {
            session->currentPlan = job->id;
            session->goalText = job->goalText;
            session->planOptions = job->options;
            session->done.assign(job->result["actions"].size(), false);
            session->invalid = false;
            session->stalled.clear();
            becameCurrent = true;
          } else if (session->updatesApplied != job->sessionUpdates &&
                     job->options.value("replan", true)) {
            retry = invalidation(*session, job->id, job->goalText, job->options,
                                 "world changed while planning: " + refused);
          } else {
            std::string why = "the plan found is not executable: " + refused;
            if (markStalled(*session, why)) stallToSay = why;
          }
        }
      }
      if (!refused.empty()) {
        std::lock_guard l2(mutex_);
        job->refused = refused;
      }
      markFinished();
    }
    try {
      store_->putPlan({job->id, job->sessionId, jobJson(*job), nowMs()});
    } catch (const StoreError& e) {
      spdlog::error("storing plan {}: {}", job->id, e.what());
    }
    json ev = {{"plan", job->id},
               {"version", job->version},
               {"status", job->status},
               {"result_status", job->result.value("status", "")},
               {"cost", job->result.value("cost", json())}};
    if (job->status == "succeeded") {
      session->events->publish("plan_found", ev);
      if (!job->replaces.empty() && becameCurrent)
        session->events->publish(
            "replanned",
            {{"plan", job->id}, {"replaces", job->replaces}, {"version", job->version}});
    } else {
      session->events->publish(job->status == "cancelled" ? "plan_cancelled" : "plan_failed", ev);
    }
    if (!stallToSay.empty()) publishStall(*session, job->id, stallToSay);
    if (retry) replan(session, std::move(retry));
  }
  // Waiters hand their answer to their connection's strand: called here, not through one more
  // hop on the io_context (a thread wake-up per request).
  for (auto& w : resultWaiters) w();
  if (waiters.empty()) return;
  Response r;
  {
    std::lock_guard lock(mutex_);
    r = jobResponse(*job);
  }
  for (auto& w : waiters) w(r);
}

Response Service::jobResponse(const Job& job) const {
  if (!job.finished() || !job.resultText) return ok(jobJson(job));
  json envelope = jobJson(job, false);
  std::string text = envelope.dump();
  text.pop_back();  // the closing brace: the result goes last
  text += ",\"result\":";
  text += *job.resultText;
  text += '}';
  Response r;
  r.raw = std::make_shared<const std::string>(std::move(text));
  return r;
}

json Service::jobJson(const Job& job, bool withResult) const {
  json out = {{"id", job.id},
              {"status", job.status},
              {"goal", job.goalText},
              {"options", job.options},
              {"created_ms", job.createdMs}};
  if (!job.sessionId.empty()) {
    out["session"] = job.sessionId;
    out["version"] = job.version;
  }
  if (!job.replaces.empty()) out["replaces"] = job.replaces;
  if (!job.refused.empty()) out["refused"] = job.refused;
  if (withResult && job.finished()) out["result"] = job.result;
  return out;
}

void Service::postPlan(const std::string& sessionId, const json& body,
                       std::function<void(Response)> done) {
  std::shared_ptr<Session> s;
  {
    std::lock_guard lock(mutex_);
    s = findIn(sessions_, sessionId);
  }
  if (!s) return done(errorResponse(404, "not_found", "no session " + sessionId));
  std::string goalText = body["goal"].get<std::string>();
  Goal goal;
  try {
    goal = compileGoal(*s->model, goalText);
  } catch (const DiagnosticError& e) {
    return done(
        errorResponse(400, "invalid_goal", e.what(),
                      {{"path", "/goal"}, {"diagnostics", diagnosticsJson(e.diagnostics())}}));
  }
  std::unique_ptr<State> snapshot;
  uint64_t snapshotUpdates = 0;
  {
    std::lock_guard lock(s->mutex);
    snapshot = std::make_unique<State>(*s->world);
    snapshotUpdates = s->updatesApplied;
    s->replansLeft = kReplansPerUpdate;
  }
  Response err;
  json options = body.value("options", json::object());
  auto job = submit(s, s->model, std::move(snapshot), std::move(goal), goalText, options, &err, "",
                    false, snapshotUpdates);
  if (!job) return done(err);
  Response r =
      ok({{"id", job->id}, {"status", "queued"}, {"version", job->version}, {"session", sessionId}},
         202);
  r.headers.push_back({"Location", "/v1/plans/" + job->id});
  done(r);
}

void Service::getPlan(const std::string& id, int64_t waitMs, std::function<void(Response)> done) {
  std::shared_ptr<Job> job;
  {
    std::lock_guard lock(mutex_);
    auto it = jobs_.find(id);
    if (it == jobs_.end()) return done(errorResponse(404, "not_found", "no plan " + id));
    job = it->second;
    if (job->finished() || waitMs <= 0) return done(jobResponse(*job));
    // Long-poll: answer when the job finishes or the wait expires, whichever comes first.
    auto answered = std::make_shared<std::atomic<bool>>(false);
    auto timer =
        std::make_shared<boost::asio::steady_timer>(io_, std::chrono::milliseconds(waitMs));
    job->waiters.push_back([done, answered, timer](Response r) {
      if (answered->exchange(true)) return;
      timer->cancel();
      done(std::move(r));
    });
    timer->async_wait([this, job, done, answered, timer](const boost::system::error_code&) {
      if (answered->exchange(true)) return;
      Response r;
      {
        std::lock_guard lock(mutex_);
        r = jobResponse(*job);
      }
      done(std::move(r));
    });
  }
}

Response Service::deletePlan(const std::string& id) {
  std::lock_guard lock(mutex_);
  auto it = jobs_.find(id);
  if (it == jobs_.end()) return errorResponse(404, "not_found", "no plan " + id);
  Job& job = *it->second;
  if (job.finished())
    return errorResponse(409, "finished", "plan " + id + " is already " + job.status,
                         {{"status", job.status}});
  job.cancel = true;
  return ok({{"id", id}, {"status", "cancelling"}}, 202);
}

std::shared_ptr<const Model> Service::cachedModel(const std::string& key) {
  std::lock_guard lock(cacheMutex_);
  for (auto it = modelCache_.begin(); it != modelCache_.end(); ++it)
    if (it->first == key) {
      // Most recently used first.
      auto entry = *it;
      modelCache_.erase(it);
      modelCache_.push_front(entry);
      return entry.second;
    }
  return nullptr;
}

void Service::cacheModel(const std::string& key, std::shared_ptr<const Model> model) {
  std::lock_guard lock(cacheMutex_);
  modelCache_.push_front({key, std::move(model)});
  while (modelCache_.size() > 16) modelCache_.pop_back();
}

// POST /v1/plan with {"hddl": {"domain", "problem"}}: the problem's own task network is the
// goal; the first plan by default (as `hatp plan --hddl`), with the IPC plan text.
void Service::postStatelessHddl(const json& body, std::function<void(Response)> done) {
  HddlInput in;
  in.domainText = body["hddl"]["domain"].get<std::string>();
  in.problemText = body["hddl"]["problem"].get<std::string>();
  HddlProblem problem;
  try {
    problem = compileHddl(in, registry_);
  } catch (const DiagnosticError& e) {
    return done(
        errorResponse(400, "invalid_domain", "the HDDL domain or problem has errors",
                      {{"path", "/hddl"}, {"diagnostics", diagnosticsJson(e.diagnostics())}}));
  }
  std::string goalText;
  for (const auto& g : problem.goal) {
    if (!goalText.empty()) goalText += "; ";
    goalText += g.text;
  }
  json options = body.value("options", json::object());
  if (!options.contains("mode")) options["mode"] = "first";
  auto state = std::make_unique<State>(*problem.model);
  Response err;
  auto job = submit(nullptr, problem.model, std::move(state), std::move(problem.goal), goalText,
                    options, &err, "", true);
  if (!job) return done(err);
  answerWhenFinished(job, std::move(done));
}

void Service::postStatelessPlan(const json& body, std::function<void(Response)> done) {
  if (body.contains("hddl")) return postStatelessHddl(body, std::move(done));
  ModelInput in;
  in.domainName = "domain";
  in.domainText = body["domain"].get<std::string>();
  if (body.contains("state")) in.states.push_back({"state", body["state"].get<std::string>()});
  if (body.contains("functions"))
    for (auto& [name, value] : body["functions"].items())
      in.functionBindings.push_back(name + "=" +
                                    (value.is_string() ? value.get<std::string>() : value.dump()));
  json options = body.value("options", json::object());
  try {
    addRequestRules(in, options.value("social_rules", json()));
  } catch (const std::invalid_argument& e) {
    return done(
        errorResponse(400, "invalid_options", e.what(), {{"path", "/options/social_rules/add"}}));
  }
  // Scripts send the same domain again and again: compiled models are cached by their text.
  std::string key = in.domainText + '\x1f' + (in.states.empty() ? "" : in.states[0].second);
  for (const auto& f : in.functionBindings) key += '\x1f' + f;
  for (const auto& [name, text] : in.socialRules) key += '\x1e' + text;
  std::shared_ptr<const Model> model = cachedModel(key);
  if (!model) {
    try {
      model = compileModel(in, registry_);
    } catch (const DiagnosticError& e) {
      return done(
          errorResponse(400, "invalid_domain", "the domain or state has errors",
                        {{"path", "/domain"}, {"diagnostics", diagnosticsJson(e.diagnostics())}}));
    }
    cacheModel(key, model);
  }
  std::string goalText = body["goal"].get<std::string>();
  Goal goal;
  try {
    goal = compileGoal(*model, goalText);
  } catch (const DiagnosticError& e) {
    return done(
        errorResponse(400, "invalid_goal", e.what(),
                      {{"path", "/goal"}, {"diagnostics", diagnosticsJson(e.diagnostics())}}));
  }
  auto state = std::make_unique<State>(*model);
  Response err;
  auto job = submit(nullptr, model, std::move(state), std::move(goal), goalText, options, &err);
  if (!job) return done(err);
  answerWhenFinished(job, std::move(done));
}

void Service::answerWhenFinished(const std::shared_ptr<Job>& job,
                                 std::function<void(Response)> done) {
  // Answer with the plan itself (its result, serialized once) when the job finishes; the job
  // is then forgotten.
  std::lock_guard lock(mutex_);
  auto finishOnce = [this, done, job] {
    Response plain;
    {
      std::lock_guard l(mutex_);
      if (job->resultText)
        plain.raw = job->resultText;
      else  // cancelled before it ran: finishJob has not serialized it yet
        plain.body = job->result;
      jobs_.erase(job->id);
    }
    done(std::move(plain));
  };
  if (job->finished()) {
    boost::asio::post(io_, finishOnce);
  } else {
    job->resultWaiters.push_back(std::move(finishOnce));
  }
}

Response Service::update(const std::string& sessionId, const json& body) {
  return postUpdate(sessionId, body);
}

// postUpdate for several bodies with one journal commit: at thousands of updates per second
// the commit is most of the cost. The outcome is that of the bodies posted one by one: the plan
// is checked after each (so that an update that breaks it and the next that repairs it still
// replan), and the invalidations and replans follow the commit, each after the update that
// caused it.
std::vector<Response> Service::updateGroup(const std::string& id, const std::vector<json>& bodies) {
  std::vector<Response> out(bodies.size());
  std::shared_ptr<Session> s;
  {
    std::lock_guard lock(mutex_);
    s = findIn(sessions_, id);
  }
  if (!s) {
    for (auto& r : out) r = errorResponse(404, "not_found", "no session " + id);
    return out;
  }
  std::vector<json> summaries(bodies.size());
  std::vector<int64_t> seqs(bodies.size(), 0);
  std::vector<size_t> applied;  // indices of the bodies applied (tentatively)
  std::vector<std::unique_ptr<Invalidation>> invalidations(bodies.size());
  {
    std::lock_guard lock(s->mutex);
    size_t worldMark = s->world->mark();
    std::vector<size_t> beliefMarks;
    for (auto& [a, b] : s->beliefs) beliefMarks.push_back(b->mark());
    const size_t geometryMark = s->geometry ? s->geometry->mark() : 0;
    std::vector<bool> doneBefore = s->done;
    bool invalidBefore = s->invalid, replanPendingBefore = s->replanPending;
    int64_t lastSeqBefore = s->lastSeq;
    s->runUndo.clear();
    std::vector<std::pair<std::string, std::optional<int64_t>>> sourcesBefore;
    std::vector<StoredUpdate> stored;
    for (size_t i = 0; i < bodies.size(); ++i) {
      const json& body = bodies[i];
      int64_t seq = body.contains("seq") ? body["seq"].get<int64_t>() : s->lastSeq + 1;
      if (seq <= s->lastSeq) {
        out[i] =
            ok({{"applied", false},
                {"seq", seq},
                {"last_seq", s->lastSeq},
                {"reason", "duplicate or stale sequence number: already applied or superseded"}});
        continue;
      }
      std::string source = body.value("source", "");
      int64_t sourceSeq = body.value("source_seq", int64_t(0));
      auto it = s->sourceSeqs.find(source);
      if (sourceSeq > 0 && it != s->sourceSeqs.end() && sourceSeq <= it->second) {
        out[i] = ok({{"applied", false},
                     {"source", source},
                     {"source_seq", sourceSeq},
                     {"last_source_seq", it->second},
                     {"reason", "duplicate or stale source_seq: already applied or superseded"}});
        continue;
      }
      json body2 = body;
      body2["seq"] = seq;
      if (auto err = applyUpdate(*s, body2, false, &summaries[i])) {  // undoes its own part
        out[i] = *err;
        continue;
      }
      const json& st = summaries[i]["action_status"];
      if (body2.contains("action_status")) {
        body2["action_status"]["_effects_applied"] = st["effects_applied"];
        body2["action_status"]["_accepted"] = !st.contains("ignored");
      }
      stored.push_back({id, seq, std::move(body2), nowMs()});
      seqs[i] = seq;
      s->lastSeq = seq;
      if (sourceSeq > 0) {
        sourcesBefore.emplace_back(
            source, it == s->sourceSeqs.end() ? std::nullopt : std::optional<int64_t>(it->second));
        s->sourceSeqs[source] = sourceSeq;
      }
      applied.push_back(i);
      bool failedAction =
          st.is_object() && st.value("status", "") == "failed" && !st.contains("ignored");
      invalidations[i] = planCheck(*s, failedAction ? "an action failed" : "world update");
    }
    std::string storeError;
    try {
      std::vector<bool> fresh = store_->appendUpdates(stored);
      if (std::find(fresh.begin(), fresh.end(), false) != fresh.end())
        storeError = "sequence number already stored";
    } catch (const StoreError& e) {
      storeError = e.what();
    }
    if (!storeError.empty()) {
      s->world->undoTo(worldMark);
      if (s->geometry) s->geometry->rollback(geometryMark);
      size_t k = 0;
      for (auto& [a, b] : s->beliefs) b->undoTo(beliefMarks[k++]);
      s->done = doneBefore;
      s->invalid = invalidBefore;
      s->replanPending = replanPendingBefore;
      s->lastSeq = lastSeqBefore;
      s->undoRuns();
      for (auto r = sourcesBefore.rbegin(); r != sourcesBefore.rend(); ++r) {
        if (r->second)
          s->sourceSeqs[r->first] = *r->second;
        else
          s->sourceSeqs.erase(r->first);
      }
      for (size_t i : applied) out[i] = errorResponse(500, "storage_error", storeError);
      return out;
    }
    s->world->commit();
    for (auto& [a, b] : s->beliefs) b->commit();
    s->runUndo.clear();
  }
  for (size_t i : applied) {
    json event = {{"seq", seqs[i]}};
    for (auto& [k, v] : summaries[i].items()) event[k] = v;
    s->events->publish("update_applied", event);
    if (invalidations[i]) replan(s, std::move(invalidations[i]));
    json answer = {{"applied", true}, {"seq", seqs[i]}};
    for (auto& [k, v] : summaries[i].items()) answer[k] = v;
    out[i] = ok(answer);
  }
  return out;
}

std::optional<Service::ExecutionView> Service::executionView(const std::string& sessionId,
                                                             const std::string& knownPlan) {
  std::shared_ptr<Session> s;
  {
    std::lock_guard lock(mutex_);
    s = findIn(sessions_, sessionId);
  }
  if (!s) return std::nullopt;
  ExecutionView v;
  std::lock_guard lock(s->mutex);
  v.plan = s->currentPlan;
  v.goal = s->goalText;
  v.version = s->version;
  v.invalid = s->invalid;
  v.replanPending = s->replanPending;
  v.done = s->done;
  v.running.assign(v.done.size(), false);
  for (const auto& [plan, action] : s->running) {
    if (plan != v.plan)
      v.carried.emplace_back(plan, static_cast<uint32_t>(action));
    else if (action < v.running.size())
      v.running[action] = true;
  }
  v.options = s->planOptions;
  if (!v.plan.empty()) {
    std::lock_guard l2(mutex_);
    auto job = findIn(jobs_, v.plan);
    if (job) {
      v.version = job->version;
      v.replaces = job->replaces;
      if (v.plan != knownPlan) v.result = job->result;
    }
  }
  return v;
}

void Service::watchSessions(
    std::function<void(const std::string&, std::shared_ptr<EventLog>)> watcher) {
  std::vector<std::pair<std::string, std::shared_ptr<EventLog>>> existing;
  {
    std::lock_guard lock(mutex_);
    sessionWatcher_ = watcher;
    for (auto& [id, s] : sessions_) existing.emplace_back(id, s->events);
  }
  for (auto& [id, log] : existing) watcher(id, log);
}

std::shared_ptr<EventLog> Service::events(const std::string& sessionId) {
  std::lock_guard lock(mutex_);
  auto s = findIn(sessions_, sessionId);
  return s ? s->events : nullptr;
}

}  // namespace hatp::server
