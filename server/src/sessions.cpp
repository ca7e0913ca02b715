// Sessions: built from their request (state, scene, agents, initial beliefs), read as JSON
// (world, beliefs, divergences), deleted.
#include <algorithm>

#include "hatp/beliefs/analysis.hpp"
#include "hatp/beliefs/tracker.hpp"
#include "hatp/gtp/scene.hpp"
#include "hatp/planning.hpp"
#include "responses.hpp"
#include "service_state.hpp"
#include "world_json.hpp"

namespace hatp::server {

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

// The session's occupied voxels (GET /v1/sessions/{id}/occupancy[?keys=true]).
Response Service::getOccupancy(const std::string& id, bool keys) {
  std::shared_ptr<Session> s;
  {
    std::lock_guard lock(mutex_);
    s = findIn(sessions_, id);
  }
  if (!s) return errorResponse(404, "not_found", "no session " + id);
  if (!s->geometry)
    return errorResponse(404, "not_found", "session " + id + " has no scene (no occupancy map)");
  return ok(s->geometry->occupancyJson(keys));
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
  {
    // Under the session's lock, so that the snapshotter (which checks under it that the
    // session still exists) writes no snapshot after the store deleted the session's.
    std::lock_guard sessionLock(s->mutex);
    try {
      store_->deleteSession(id);
    } catch (const StoreError& e) {
      return errorResponse(500, "storage_error", e.what());
    }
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

}  // namespace hatp::server
