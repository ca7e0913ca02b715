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

}  // namespace hatp::server
