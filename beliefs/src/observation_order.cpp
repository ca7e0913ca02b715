#include "hatp/beliefs/observation_order.hpp"

#include <algorithm>
#include <map>

#include "hatp/eval.hpp"

namespace hatp::beliefs {

namespace {

using Access = AccessLog::Access;

bool accessLess(const Access& a, const Access& b) {
  return a.attr != b.attr ? a.attr < b.attr : a.entity < b.entity;
}

// The facts a replay step depends on, for one action.
class Reads {
 public:
  Reads(const Model& m, State& world) : m_(m), world_(world) {}

  // fn(a, b) evaluated in the world with its reads logged; its truth.
  bool predicate(uint32_t fn, Value a, Value b) {
    const FunctionInfo& f = m_.functions[fn];
    if (f.external || f.body == kNone) return false;
    frame_.assign(std::max<size_t>(f.frameSize, 2), kNull);
    frame_[0] = a;
    frame_[1] = b;
    Evaluator ev(m_, world_);
    ev.log = &log_;
    try {
      Value v = ev.eval(f.body, frame_.data());
      return v != 0 && v != kNull;
    } catch (const EvalError&) {
      return false;
    }
  }
  void add(AttrId attr, EntityId entity) { log_.reads.push_back({attr, entity}); }
  // What was read, without the attributes no action writes; sorted, unique. Cleared.
  std::vector<Access> take() {
    std::vector<Access> out;
    for (const Access& r : log_.reads)
      if (!m_.attributes[r.attr].isStatic && !m_.attributes[r.attr].derived) out.push_back(r);
    log_.clear();
    std::sort(out.begin(), out.end(), accessLess);
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }

 private:
  const Model& m_;
  State& world_;
  AccessLog log_;
  std::vector<Value> frame_;
};

}  // namespace

std::vector<CausalLink> observationOrderings(const BeliefModel& bm, const State& initial,
                                             const Plan& plan) {
  std::vector<CausalLink> out;
  if (!bm.declared || bm.agents.empty() || !bm.model) return out;
  const Model& m = *bm.model;
  const auto n = static_cast<uint32_t>(plan.actions.size());
  State world = initial;
  Reads reads(m, world);
  std::vector<std::vector<Access>> depends(n);
  std::map<std::pair<AttrId, EntityId>, std::vector<uint32_t>> writers;
  std::vector<Value> frame;
  std::vector<EntityId> participants;
  std::vector<uint32_t> watchers;  // indices of tracked agents that do not take part
  AccessLog effects;
  for (uint32_t i = 0; i < n; ++i) {
    const PlanAction& pa = plan.actions[i];
    const ActionSchema& schema = m.actions[pa.action];
    participants.clear();
    for (uint32_t p : schema.agentParams)
      if (p < pa.args.size() && pa.args[p] != kNull)
        participants.push_back(static_cast<EntityId>(pa.args[p]));
    watchers.clear();
    for (uint32_t k = 0; k < bm.agents.size(); ++k)
      if (std::find(participants.begin(), participants.end(), bm.agents[k]) == participants.end())
        watchers.push_back(k);
    auto copresence = [&] {
      if (bm.copresence == kNone) return;
      for (uint32_t k : watchers)
        for (EntityId p : participants) reads.predicate(bm.copresence, bm.agents[k], p);
    };
    copresence();  // who was there before the action
    std::vector<Access> before = reads.take();

    frame.assign(std::max<size_t>(schema.frameSize, pa.args.size()), kNull);
    std::copy(pa.args.begin(), pa.args.end(), frame.begin());
    Evaluator ev(m, world);
    effects.clear();
    ev.log = &effects;
    ev.alternative = pa.alternative;
    ev.applyEffects(schema.effectsBegin, schema.effectsEnd, frame.data());

    bool observable = false;
    for (const Access& w : effects.writes) {
      writers[{w.attr, w.entity}].push_back(i);
      for (uint32_t r : bm.observableByAttr[w.attr]) {
        const ObservationRule& rule = bm.observable[r];
        if (!m.isInstance(w.entity, rule.type)) continue;
        observable = true;
        if (rule.predicate != kNone)
          for (uint32_t k : watchers) reads.predicate(rule.predicate, bm.agents[k], w.entity);
      }
    }
    if (observable) {
      copresence();  // and after it
      depends[i] = before;
    }
    // Situation assessment by the tracked participants: what they learn, and from where.
    for (EntityId p : participants) {
      if (bm.tracked(p) < 0) continue;
      for (const ObservationRule& rule : bm.inferable)
        for (EntityId e : m.types[rule.type].members)
          if (rule.predicate != kNone && reads.predicate(rule.predicate, p, e))
            reads.add(rule.attr, e);
    }
    std::vector<Access> after = reads.take();
    std::vector<Access>& d = depends[i];
    d.insert(d.end(), after.begin(), after.end());
    std::sort(d.begin(), d.end(), accessLess);
    d.erase(std::unique(d.begin(), d.end()), d.end());
  }
  for (uint32_t i = 0; i < n; ++i)
    for (const Access& fact : depends[i]) {
      auto it = writers.find({fact.attr, fact.entity});
      if (it == writers.end()) continue;
      for (uint32_t j : it->second)
        if (j != i)
          out.push_back(
              {std::min(i, j), std::max(i, j), fact.attr, fact.entity, CausalLink::Observation});
    }
  std::sort(out.begin(), out.end(), [](const CausalLink& a, const CausalLink& b) {
    return std::tie(a.from, a.to, a.attr, a.entity) < std::tie(b.from, b.to, b.attr, b.entity);
  });
  out.erase(std::unique(out.begin(), out.end(),
                        [](const CausalLink& a, const CausalLink& b) {
                          return a.from == b.from && a.to == b.to && a.attr == b.attr &&
                                 a.entity == b.entity;
                        }),
            out.end());
  return out;
}

}  // namespace hatp::beliefs
