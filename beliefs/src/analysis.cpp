#include "hatp/beliefs/analysis.hpp"

#include <algorithm>

#include "hatp/beliefs/tracker.hpp"
#include "hatp/eval.hpp"
#include "hatp/plan_io.hpp"

namespace hatp::beliefs {

using nlohmann::json;

std::vector<Divergence> divergences(const State& world, const State& belief) {
  const Model& m = world.model();
  std::vector<Divergence> out;
  for (AttrId a = 0; a < m.attributes.size(); ++a) {
    const AttributeInfo& info = m.attributes[a];
    for (EntityId e : m.types[info.owner].members) {
      if (!differs(world, belief, a, e)) continue;
      Divergence d;
      d.attr = a;
      d.entity = e;
      if (info.isSet) {
        auto w = world.set(a, e), b = belief.set(a, e);
        d.worldSet.assign(w.begin(), w.end());
        d.beliefSet.assign(b.begin(), b.end());
      } else {
        d.world = world.atom(a, e);
        d.belief = belief.atom(a, e);
      }
      out.push_back(std::move(d));
    }
  }
  return out;
}

BeliefReport analysePlanBeliefs(const BeliefModel& bm, const State& world0,
                                const std::vector<State>& beliefs, const Plan& plan) {
  const Model& m = *bm.model;
  BeliefReport report;
  report.agents = bm.agents;
  State world = world0;
  // The tracker does not own the model here: an aliasing pointer without an owner.
  BeliefTracker tracker(std::shared_ptr<const BeliefModel>(std::shared_ptr<void>(), &bm), beliefs);
  auto snapshot = [&] {
    std::vector<std::vector<Divergence>> perAgent;
    for (uint32_t k = 0; k < tracker.agents(); ++k)
      perAgent.push_back(divergences(world, tracker.belief(k)));
    report.steps.push_back(std::move(perAgent));
  };
  snapshot();
  // Per action: the tracked agents acting in it and what its preconditions read.
  std::vector<uint64_t> actors(plan.actions.size(), 0);
  std::vector<std::vector<AccessLog::Access>> reads(plan.actions.size());
  std::vector<Value> frame;
  AccessLog log;
  for (uint32_t i = 0; i < plan.actions.size(); ++i) {
    const PlanAction& pa = plan.actions[i];
    const ActionSchema& schema = m.actions[pa.action];
    frame.assign(std::max<size_t>(schema.frameSize, pa.args.size()), kNull);
    std::copy(pa.args.begin(), pa.args.end(), frame.begin());
    int32_t inform = bm.informByAction[pa.action];
    // The actor relies on its beliefs (see BeliefTracker::beforeApply).
    if (!schema.agentParams.empty()) {
      int32_t k = bm.tracked(pa.args[schema.agentParams[0]]);
      if (k >= 0) actors[i] |= uint64_t(1) << k;
    }
    if (inform >= 0) report.syncActions.push_back(i);
    Evaluator ev(m, world);
    log.clear();
    ev.log = &log;
    ev.test(schema.precondition, frame.data());
    reads[i] = log.reads;
    StepView view{pa.action, std::span<const Value>(pa.args), pa.cost, pa.duration};
    if (!tracker.beforeApply(view, world, nullptr))
      report.blocked.push_back({i, tracker.lastBlock().agent});
    log.clear();
    ev.applyEffects(schema.effectsBegin, schema.effectsEnd, frame.data());
    ev.log = nullptr;
    view.writes = log.writes;
    tracker.afterApply(view, world);
    snapshot();
  }
  // Relevance: scan forward from each step for the agent's next action reading the fact.
  auto diverging = [&](size_t step, uint32_t k, const Divergence& d) {
    for (const Divergence& x : report.steps[step][k])
      if (x.attr == d.attr && x.entity == d.entity) return true;
    return false;
  };
  size_t n = plan.actions.size();
  for (size_t s = 0; s < report.steps.size(); ++s)
    for (uint32_t k = 0; k < report.steps[s].size(); ++k)
      for (Divergence& d : report.steps[s][k]) {
        for (size_t j = s; j < n; ++j) {
          const PlanAction& pa = plan.actions[j];
          if (actors[j] & (uint64_t(1) << k)) {
            bool reads_it = std::any_of(reads[j].begin(), reads[j].end(), [&](const auto& r) {
              return r.attr == d.attr && r.entity == d.entity;
            });
            if (reads_it) {
              d.neededBy = static_cast<int64_t>(j);
              break;
            }
          }
          bool synced = false;
          if (int32_t inf = bm.informByAction[pa.action]; inf >= 0) {
            const InformSpec& spec = bm.informs[inf];
            synced = bm.tracked(pa.args[spec.listener]) == static_cast<int32_t>(k) &&
                     pa.args[spec.subject] == static_cast<Value>(d.entity) &&
                     std::binary_search(spec.attrs.begin(), spec.attrs.end(), d.attr);
          }
          if (!diverging(j + 1, k, d)) {
            if (!synced) break;  // learnt by observation: nothing to communicate
            if (d.syncedBy < 0) d.syncedBy = static_cast<int64_t>(j);
          }
        }
        d.matters = d.neededBy >= 0;
      }
  return report;
}

bool applyObserved(const BeliefModel& bm, State& world, const std::map<EntityId, State*>& beliefs,
                   uint32_t action, std::span<const Value> args, bool evenIfBlocked) {
  const Model& m = *bm.model;
  const ActionSchema& schema = m.actions[action];
  // The tracker works on copies: its undo entries must not outlive it on the caller's trail.
  State scratch = world;
  std::vector<State> initial = initialBeliefs(bm, world);
  for (size_t k = 0; k < bm.agents.size(); ++k)
    if (auto it = beliefs.find(bm.agents[k]); it != beliefs.end() && it->second)
      initial[k] = *it->second;
  BeliefTracker tracker(std::shared_ptr<const BeliefModel>(std::shared_ptr<void>(), &bm),
                        std::move(initial));
  std::vector<Value> frame(std::max<size_t>(schema.frameSize, args.size()), kNull);
  std::copy(args.begin(), args.end(), frame.begin());
  StepView view{action, args, 0, 0};
  if (!tracker.beforeApply(view, scratch, nullptr) && !evenIfBlocked) return false;
  AccessLog log;
  Evaluator ev(m, scratch);
  ev.log = &log;
  ev.applyEffects(schema.effectsBegin, schema.effectsEnd, frame.data());
  view.writes = log.writes;
  tracker.afterApply(view, scratch);
  // The same effects on the caller's world, then the beliefs back.
  Evaluator wev(m, world);
  std::copy(args.begin(), args.end(), frame.begin());
  wev.applyEffects(schema.effectsBegin, schema.effectsEnd, frame.data());
  // Changed fact by fact through the beliefs' own trails, so that a caller's undo still works.
  std::vector<Value> scratchSet;
  for (size_t k = 0; k < bm.agents.size(); ++k) {
    auto it = beliefs.find(bm.agents[k]);
    if (it == beliefs.end() || !it->second) continue;
    const State& learnt = tracker.belief(static_cast<uint32_t>(k));
    State& target = *it->second;
    for (AttrId a = 0; a < m.attributes.size(); ++a)
      for (EntityId e : m.types[m.attributes[a].owner].members) {
        if (!differs(learnt, target, a, e)) continue;
        if (!m.attributes[a].isSet) {
          target.assign(a, e, learnt.atom(a, e));
          continue;
        }
        auto want = learnt.set(a, e);
        scratchSet.assign(target.set(a, e).begin(), target.set(a, e).end());
        for (Value v : scratchSet)
          if (!std::binary_search(want.begin(), want.end(), v)) target.erase(a, e, v);
        for (Value v : want) target.insert(a, e, v);
      }
  }
  return true;
}

void applyExecuted(const Model& m, const BeliefModel* bm, State& world,
                   const std::map<EntityId, State*>& beliefs, uint32_t action,
                   std::span<const Value> frame) {
  const ActionSchema& schema = m.actions[action];
  std::map<EntityId, State*> tracked;
  if (bm)
    for (auto& [agent, belief] : beliefs)
      if (bm->tracked(agent) >= 0) tracked[agent] = belief;
  // The evaluator writes into the frame (the action's locals): each state gets a fresh copy.
  std::vector<Value> f;
  auto applyAll = [&](State& state) {
    f.assign(frame.begin(), frame.end());
    f.resize(std::max<size_t>(schema.frameSize, f.size()), kNull);
    Evaluator ev(m, state);
    ev.applyEffects(schema.effectsBegin, schema.effectsEnd, f.data());
  };
  if (tracked.empty())
    applyAll(world);
  else
    applyObserved(*bm, world, tracked, action, frame.first(schema.params.size()));
  for (auto& [agent, belief] : beliefs)
    if (!tracked.count(agent)) applyAll(*belief);
}

json divergenceJson(const Model& m, const Divergence& d, bool withRelevance) {
  const AttributeInfo& info = m.attributes[d.attr];
  json j = {{"entity", m.entities[d.entity].name}, {"attribute", info.name}};
  if (info.isSet) {
    json w = json::array(), b = json::array();
    for (Value v : d.worldSet) w.push_back(valueToJson(m, info.valueType, v));
    bool known = d.beliefSet.empty() || d.beliefSet.front() != kUnknown;
    for (Value v : d.beliefSet)
      if (v != kUnknown) b.push_back(valueToJson(m, info.valueType, v));
    j["world"] = w;
    j["belief"] = known ? b : json();
    j["known"] = known;
  } else {
    bool known = d.belief != kUnknown;
    j["world"] = valueToJson(m, info.valueType, d.world);
    j["belief"] = known ? valueToJson(m, info.valueType, d.belief) : json();
    j["known"] = known;
  }
  if (withRelevance) {
    j["matters"] = d.matters;
    j["needed_by"] = d.neededBy >= 0 ? json(d.neededBy) : json();
    j["synced_by"] = d.syncedBy >= 0 ? json(d.syncedBy) : json();
  }
  return j;
}

json reportToJson(const BeliefModel& bm, const BeliefReport& report) {
  const Model& m = *bm.model;
  json agents = json::array();
  for (EntityId a : report.agents) agents.push_back(m.entities[a].name);
  json blocked = json::array();
  for (const auto& [action, agent] : report.blocked)
    blocked.push_back(
        {{"action", action},
         {"agent",
          agent < report.agents.size() ? json(m.entities[report.agents[agent]].name) : json()}});
  json steps = json::array();
  for (size_t s = 0; s < report.steps.size(); ++s) {
    json per = json::object();
    for (uint32_t k = 0; k < report.steps[s].size(); ++k) {
      json list = json::array();
      for (const Divergence& d : report.steps[s][k]) list.push_back(divergenceJson(m, d, true));
      per[m.entities[report.agents[k]].name] = std::move(list);
    }
    steps.push_back({{"after", s == 0 ? json() : json(s - 1)}, {"divergences", std::move(per)}});
  }
  return {{"agents", agents},
          {"sync_actions", report.syncActions},
          {"blocked", blocked},
          {"steps", steps}};
}

}  // namespace hatp::beliefs
