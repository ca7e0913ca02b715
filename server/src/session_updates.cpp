// Session updates: world changes, observations, scene changes and action status reports,
// ordered, deduplicated, journaled, then announced and checked against the plan.
#include <spdlog/spdlog.h>

#include <algorithm>

#include "hatp/beliefs/analysis.hpp"
#include "hatp/eval.hpp"
#include "hatp/gtp/scene.hpp"
#include "responses.hpp"
#include "service_state.hpp"
#include "world_json.hpp"

namespace hatp::server {

void Service::eachRunning(
    Session& s, bool current,
    const std::function<void(const json& planAction, uint32_t id, std::vector<Value>& frame)>& fn) {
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
    if (index < actions.size() && planActionFrame(*s.model, actions[index], id, frame))
      fn(actions[index], id, frame);
  }
}

void Service::assumeRunning(Session& s, State& world, const std::map<EntityId, State*>& beliefs,
                            bool current) {
  eachRunning(s, current, [&](const json&, uint32_t id, std::vector<Value>& frame) {
    beliefs::applyExecuted(*s.model, s.observed(), world, beliefs, id, frame);
  });
}

std::optional<Response> Service::applyUpdate(Session& s, const json& body, bool replaying,
                                             json* summary) {
  const Model& m = *s.model;
  // What this update changed so far is undone by the caller's savepoint.
  auto fail = [&](const std::string& path, const std::string& why) {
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
    // A report on a plan this session never had is the reporter's mistake: said, not ignored.
    if (!replaying && (!job || job->sessionId != s.id))
      return fail("/action_status/plan",
                  "a plan of session " + s.id + " (there is no plan " + planId + " in it)");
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
      bool earlier = job && currentJob && job->sessionId == s.id &&
                     job->status == JobStatus::Succeeded && job->version < currentJob->version &&
                     index < actions.size();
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
        beliefs::applyExecuted(m, s.observed(), *s.world, beliefs, actionId, frame);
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
                 status == "succeeded" ? Session::Run::Succeeded : Session::Run::Failed);
      else if (!known)
        s.setRun(planId, index, Session::Run::Started);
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
  // Occupancy updates last: checked whole here, applied to the octree when the update is
  // journaled (Savepoint::commit), so nothing before them needs undoing in the map.
  json occupancyInfo = nullptr;
  if (body.contains("occupancy")) {
    if (!s.geometry) return fail("/occupancy", "a session created with a scene");
    try {
      occupancyInfo = s.geometry->applyOccupancy(body["occupancy"]);
    } catch (const gtp::SceneError& e) {
      return fail("/occupancy" + e.path(), e.message());
    }
  }
  if (summary) *summary = {{"changes", changes}, {"action_status", statusInfo}};
  if (summary && !sceneInfo.is_null()) (*summary)["scene"] = sceneInfo;
  if (summary && !occupancyInfo.is_null()) (*summary)["occupancy"] = occupancyInfo;
  s.updateApplied();
  return std::nullopt;
}

// Why `body` is not applied (its seq, or its source's source_seq, is not past the last one
// applied), or nullopt.
static std::optional<Response> staleUpdate(int64_t lastSeq,
                                           const std::map<std::string, int64_t>& sourceSeqs,
                                           const json& body, int64_t seq) {
  if (seq <= lastSeq)
    return ok({{"applied", false},
               {"seq", seq},
               {"last_seq", lastSeq},
               {"reason", "duplicate or stale sequence number: already applied or superseded"}});
  // Per-source numbering (the DDS front end): each source's updates apply once, in order.
  int64_t sourceSeq = body.value("source_seq", int64_t(0));
  if (sourceSeq <= 0) return std::nullopt;
  std::string source = body.value("source", "");
  auto it = sourceSeqs.find(source);
  if (it == sourceSeqs.end() || sourceSeq > it->second) return std::nullopt;
  return ok({{"applied", false},
             {"source", source},
             {"source_seq", sourceSeq},
             {"last_source_seq", it->second},
             {"reason", "duplicate or stale source_seq: already applied or superseded"}});
}

// The updates in the journal, in one transaction when there are several (at thousands of
// updates per second the commit is most of the cost). Why not, or empty.
static std::string journal(Store& store, const std::vector<StoredUpdate>& entries) {
  try {
    bool fresh = entries.size() == 1 ? store.appendUpdate(entries[0]) : [&] {
      std::vector<bool> each = store.appendUpdates(entries);
      return std::find(each.begin(), each.end(), false) == each.end();
    }();
    return fresh ? "" : "sequence number already stored";
  } catch (const StoreError& e) {
    return e.what();
  }
}

// The one update path. Under the session's lock, each body in turn is ordered and deduplicated,
// applied inside its own savepoint (an invalid body changes nothing and the next is still
// tried) and the plan checked on the world it leaves (so that a body that breaks the plan and
// the next that repairs it still replan, and a failed action always invalidates); then all
// applied bodies are journaled at once. If the journal write fails, the group's savepoint puts
// the session back as it was, plan check included. Only after the commit, and after the lock,
// each applied body is announced and its invalidation, if any, replanned.
std::vector<Response> Service::applyUpdates(const std::string& id, std::span<const json> bodies) {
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
  struct Applied {
    size_t index;
    int64_t seq;
    json summary;
    std::unique_ptr<Invalidation> invalidation;
  };
  std::vector<Applied> applied;
  {
    std::lock_guard lock(s->mutex);
    Session::Savepoint group(*s);
    std::vector<StoredUpdate> entries;
    for (size_t i = 0; i < bodies.size(); ++i) {
      const json& body = bodies[i];
      int64_t seq = body.contains("seq") ? body["seq"].get<int64_t>() : s->lastSeq + 1;
      if (auto stale = staleUpdate(s->lastSeq, s->sourceSeqs, body, seq)) {
        out[i] = std::move(*stale);
        continue;
      }
      json entry = body;
      entry["seq"] = seq;
      json summary;
      Session::Savepoint one(*s);
      if (auto err = applyUpdate(*s, entry, false, &summary)) {
        out[i] = std::move(*err);
        continue;
      }
      one.keep();
      const json& st = summary["action_status"];
      if (entry.contains("action_status")) {
        entry["action_status"]["_effects_applied"] = st["effects_applied"];
        entry["action_status"]["_accepted"] = !st.contains("ignored");
      }
      s->lastSeq = seq;
      if (int64_t sourceSeq = body.value("source_seq", int64_t(0)); sourceSeq > 0)
        s->setSourceSeq(body.value("source", ""), sourceSeq);
      bool failedAction =
          st.is_object() && st.value("status", "") == "failed" && !st.contains("ignored");
      auto inv = planCheck(*s, failedAction ? "an action failed" : "world update");
      entries.push_back({id, seq, std::move(entry), nowMs()});
      applied.push_back({i, seq, std::move(summary), std::move(inv)});
    }
    if (!entries.empty()) {
      if (std::string why = journal(*store_, entries); !why.empty()) {
        for (const Applied& a : applied) out[a.index] = errorResponse(500, "storage_error", why);
        return out;  // `group` undoes it all
      }
    }
    group.commit();
    noteJournaled(*s, entries.size());  // towards the next snapshot (snapshot.cpp)
    // The geometry has the group's occupancy updates now: the plan's stored solutions where
    // the scene or the map changed (one re-check for the group).
    if (!applied.empty())
      if (auto inv = geometricPlanCheck(*s)) {
        Applied& last = applied.back();
        if (!last.invalidation) last.invalidation = std::move(inv);
      }
  }
  for (Applied& a : applied) {
    json event = {{"seq", a.seq}};
    for (auto& [k, v] : a.summary.items()) event[k] = v;
    s->events->publish("update_applied", event);
    if (a.invalidation) replan(s, std::move(a.invalidation));
    json answer = {{"applied", true}, {"seq", a.seq}};
    for (auto& [k, v] : a.summary.items()) answer[k] = v;
    out[a.index] = ok(std::move(answer));
  }
  return out;
}

Response Service::postUpdate(const std::string& id, const json& body) {
  return std::move(applyUpdates(id, std::span(&body, 1))[0]);
}

Response Service::update(const std::string& sessionId, const json& body) {
  return postUpdate(sessionId, body);
}

std::vector<Response> Service::updateGroup(const std::string& id, const std::vector<json>& bodies) {
  return applyUpdates(id, bodies);
}

}  // namespace hatp::server
