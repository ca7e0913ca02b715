// Social rules: overrides, scores of complete plans, and the incremental measures of partial
// plans that let the search prune (see social_rules.hpp).
#include "hatp/social_rules.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <stdexcept>
#include <unordered_map>

#include "hatp/eval.hpp"
#include "hatp/streams.hpp"

namespace hatp {

using nlohmann::json;

namespace {

constexpr double kEps = 1e-9;

json number(double d) {
  if (std::floor(d) == d && std::fabs(d) < 9e15) return static_cast<int64_t>(d);
  return d;
}

// A plan step seen by the rules: from a Plan or from the search's partial plan.
struct StepRef {
  uint32_t action;
  std::span<const Value> args;
};

std::vector<StepRef> stepsOf(const Plan& plan) {
  std::vector<StepRef> out;
  out.reserve(plan.actions.size());
  for (const PlanAction& a : plan.actions) out.push_back({a.action, a.args});
  return out;
}

// The distinct agents of a step (Agent-typed arguments, actor first, NULL skipped), as
// stepAgents does for a PlanAction.
void agentsOf(const Model& m, const StepRef& s, std::vector<EntityId>& out) {
  out.clear();
  for (uint32_t p : m.actions[s.action].agentParams) {
    if (p >= s.args.size() || s.args[p] == kNull) continue;
    auto e = static_cast<EntityId>(s.args[p]);
    if (std::find(out.begin(), out.end(), e) == out.end()) out.push_back(e);
  }
}

bool contains(std::span<const EntityId> v, EntityId e) {
  return std::find(v.begin(), v.end(), e) != v.end();
}

// Does a link from an action of `from` to one of `to` count for the rule (kind and pair)?
// Only links between actions of agents count: an action without an agent is in no stream.
bool linkCounts(const Model& m, const SocialRule& r, std::span<const EntityId> from,
                std::span<const EntityId> to) {
  if (from.empty() || to.empty()) return false;
  bool cross = true, sync = false;
  for (EntityId a : to) {
    if (contains(from, a))
      cross = false;
    else
      sync = true;
  }
  if (!(r.crossStreamOnly ? cross : sync)) return false;
  if (!r.pair) return true;
  // The producer's agents against the agents that wait for it.
  for (EntityId x : from)
    for (EntityId y : to) {
      if (contains(from, y)) continue;
      if ((selectsAgent(m, r.between[0], x) && selectsAgent(m, r.between[1], y)) ||
          (selectsAgent(m, r.between[1], x) && selectsAgent(m, r.between[0], y)))
        return true;
    }
  return false;
}

// Counts the matches of a sequence pattern whose last step is at `end`.
class SequenceMatcher {
 public:
  SequenceMatcher(const Model& m, const SocialRule& r, std::span<const StepRef> steps)
      : m_(m), r_(r), steps_(steps), binding_(r.vars.size(), kNull), bound_(r.vars.size(), 0) {}

  // Matches ending at `end`; their positions go to `out` (at most `keep` of them in all).
  uint64_t countEndingAt(uint32_t end, std::vector<std::vector<uint32_t>>* out = nullptr,
                         size_t keep = 0) {
    if (r_.steps.empty()) return 0;
    out_ = out;
    keep_ = keep;
    count_ = 0;
    positions_.assign(r_.steps.size(), 0);
    uint32_t last = static_cast<uint32_t>(r_.steps.size() - 1);
    size_t mark = trail_.size();
    if (bind(last, end)) {
      positions_[last] = end;
      extend(last, end);
    }
    unbind(mark);
    return count_;
  }

 private:
  bool mentions(uint32_t pos, Value v) const {
    for (Value a : steps_[pos].args)
      if (a == v) return true;
    return false;
  }

  // Step k matched at pos: match step k-1 before it.
  void extend(uint32_t k, uint32_t pos) {
    if (k == 0) {
      ++count_;
      if (out_ && out_->size() < keep_) out_->push_back(positions_);
      return;
    }
    const bool onVar = r_.withinOn != kNone;
    const Value onValue = onVar ? binding_[r_.withinOn] : kNull;
    int64_t distance = onVar ? 1 : 0;  // the action at pos mentions the value
    for (uint32_t p = pos; p-- > 0;) {
      if (onVar) {
        if (p + 1 < pos && mentions(p + 1, onValue)) ++distance;
      } else {
        distance = pos - p;
      }
      if (r_.within >= 0 && distance > r_.within) break;
      size_t mark = trail_.size();
      if (bind(k - 1, p)) {
        positions_[k - 1] = p;
        extend(k - 1, p);
      }
      unbind(mark);
    }
  }

  bool bind(uint32_t k, uint32_t pos) {
    const PatternStepSpec& spec = r_.steps[k];
    const StepRef& s = steps_[pos];
    if (s.action != spec.action || s.args.size() != spec.args.size()) return false;
    for (size_t i = 0; i < spec.args.size(); ++i) {
      const PatternArgSpec& a = spec.args[i];
      Value v = s.args[i];
      if (a.kind == PatternArgSpec::Any) continue;
      if (a.kind == PatternArgSpec::Const) {
        if (v != a.value) return false;
        continue;
      }
      if (bound_[a.var]) {
        if (binding_[a.var] != v) return false;
        continue;
      }
      TypeId t = r_.vars[a.var].type;
      if (t != kNone && (v == kNull || v < 0 || static_cast<size_t>(v) >= m_.entities.size() ||
                         !m_.isInstance(static_cast<EntityId>(v), t)))
        return false;
      bound_[a.var] = 1;
      binding_[a.var] = v;
      trail_.push_back(a.var);
    }
    return true;
  }

  void unbind(size_t mark) {
    while (trail_.size() > mark) {
      bound_[trail_.back()] = 0;
      trail_.pop_back();
    }
  }

  const Model& m_;
  const SocialRule& r_;
  std::span<const StepRef> steps_;
  std::vector<Value> binding_;
  std::vector<char> bound_;
  std::vector<uint32_t> trail_, positions_;
  std::vector<std::vector<uint32_t>>* out_ = nullptr;
  size_t keep_ = 0;
  uint64_t count_ = 0;
};

bool conditionHolds(const Model& m, const SocialRule& r, const State& state,
                    std::vector<Value>& frame) {
  // Conditions only read the state.
  Evaluator ev(m, const_cast<State&>(state));
  frame.assign(std::max<uint32_t>(r.frameSize, 1), kNull);
  return ev.test(r.condition, frame.data());
}

// Violations of a bounded count (intricacy): how many over the bound.
uint32_t excess(double value, double bound) {
  if (value <= bound + kEps) return 0;
  return static_cast<uint32_t>(std::ceil(value - bound - kEps));
}

std::vector<EntityId> selectedAgents(const Model& m, const AgentSelector& s) {
  std::vector<EntityId> out;
  for (EntityId e = 0; e < m.entities.size(); ++e)
    if (m.isAgent(e) && selectsAgent(m, s, e)) out.push_back(e);
  return out;
}

uint32_t findRule(const std::vector<SocialRule>& rules, const std::string& name) {
  for (uint32_t i = 0; i < rules.size(); ++i)
    if (rules[i].name == name) return i;
  throw std::invalid_argument("social rules: no rule is named '" + name + "'");
}

double nonNegative(const json& v, const std::string& what) {
  if (!v.is_number() || v.get<double>() < 0)
    throw std::invalid_argument("social rules: " + what + " must be a non-negative number");
  return v.get<double>();
}

double shareValue(const json& v, const std::string& what) {
  double d = nonNegative(v, what);
  if (d > 1) throw std::invalid_argument("social rules: " + what + " is a share, between 0 and 1");
  return d;
}

}  // namespace

// ------------------------------------------------------------------ rules and overrides

bool selectsAgent(const Model& model, const AgentSelector& s, EntityId agent) {
  if (agent >= model.entities.size() || !model.isAgent(agent)) return false;
  if (s.all) return true;
  if (s.humans && model.isHuman(agent)) return true;
  if (std::find(s.entities.begin(), s.entities.end(), agent) != s.entities.end()) return true;
  for (TypeId t : s.types)
    if (model.isInstance(agent, t)) return true;
  return false;
}

const char* socialRuleKindName(SocialRuleKind kind) {
  switch (kind) {
    case SocialRuleKind::WastedTime:
      return "wasted_time";
    case SocialRuleKind::EffortBalance:
      return "effort_balance";
    case SocialRuleKind::Intricacy:
      return "intricacy";
    case SocialRuleKind::UndesirableSequence:
      return "undesirable_sequence";
    case SocialRuleKind::UndesirableState:
      return "undesirable_state";
  }
  return "?";
}

bool judgedOnPrefixes(const SocialRule& r) {
  switch (r.kind) {
    case SocialRuleKind::UndesirableSequence:
      return true;
    case SocialRuleKind::UndesirableState:
      return r.everyStep;
    case SocialRuleKind::Intricacy:
      return true;
    case SocialRuleKind::WastedTime:
      return !r.boundIsShare && r.measure != TimeMeasure::Unoccupied;
    case SocialRuleKind::EffortBalance:
      return false;
  }
  return false;
}

std::vector<SocialRule> applyRuleOverrides(const Model& model, const json& o) {
  std::vector<SocialRule> rules = model.socialRules;
  if (o.is_null()) return rules;
  if (!o.is_object())
    throw std::invalid_argument("social rules: the overrides must be a JSON object");
  for (const auto& [key, value] : o.items())
    if (key != "disable" && key != "enable" && key != "rules" && key != "online" && key != "add")
      throw std::invalid_argument("social rules: unknown key '" + key +
                                  "' (expected disable, enable, rules, online or add)");
  auto setEnabled = [&](const char* key, bool enabled) {
    if (!o.contains(key)) return;
    const json& v = o[key];
    if (v == "*") {
      for (auto& r : rules) r.enabled = enabled;
      return;
    }
    if (!v.is_array())
      throw std::invalid_argument(std::string("social rules: '") + key +
                                  "' takes a list of rule names or \"*\"");
    for (const json& name : v) {
      if (!name.is_string())
        throw std::invalid_argument(std::string("social rules: '") + key + "' takes rule names");
      rules[findRule(rules, name.get<std::string>())].enabled = enabled;
    }
  };
  setEnabled("disable", false);
  setEnabled("enable", true);
  if (o.contains("online") && !o["online"].is_boolean())
    throw std::invalid_argument("social rules: 'online' must be true or false");
  if (!o.contains("rules")) return rules;
  if (!o["rules"].is_object())
    throw std::invalid_argument("social rules: 'rules' maps rule names to settings");
  for (const auto& [name, settings] : o["rules"].items()) {
    SocialRule& r = rules[findRule(rules, name)];
    if (!settings.is_object())
      throw std::invalid_argument("social rules: the settings of '" + name + "' must be an object");
    const std::string what = "rule '" + name + "': ";
    auto kindError = [&](const std::string& key) {
      throw std::invalid_argument("social rules: " + what + "'" + key + "' does not apply to a " +
                                  socialRuleKindName(r.kind) + " rule");
    };
    if (settings.contains("penalty")) {
      r.weight = nonNegative(settings["penalty"], what + "'penalty'");
      r.hard = false;
    }
    for (const auto& [key, v] : settings.items()) {
      if (key == "penalty") continue;
      if (key == "enabled") {
        if (!v.is_boolean())
          throw std::invalid_argument("social rules: " + what + "'enabled' must be true or false");
        r.enabled = v.get<bool>();
      } else if (key == "hard") {
        if (!v.is_boolean())
          throw std::invalid_argument("social rules: " + what + "'hard' must be true or false");
        r.hard = v.get<bool>();
        if (!r.hard && !settings.contains("penalty") && r.weight <= 0) r.weight = 1;
      } else if (key == "max") {
        if (r.kind != SocialRuleKind::WastedTime && r.kind != SocialRuleKind::Intricacy)
          kindError(key);
        r.bound = nonNegative(v, what + "'max'");
        r.boundIsShare = false;
      } else if (key == "max_share") {
        if (r.kind != SocialRuleKind::WastedTime) kindError(key);
        r.bound = shareValue(v, what + "'max_share'");
        r.boundIsShare = true;
      } else if (key == "tolerance") {
        if (r.kind != SocialRuleKind::EffortBalance) kindError(key);
        r.bound = shareValue(v, what + "'tolerance'");
      } else if (key == "within") {
        if (r.kind != SocialRuleKind::UndesirableSequence) kindError(key);
        if (v == "any") {
          r.within = -1;
        } else if (v.is_number_integer() && v.get<int64_t>() >= 1) {
          r.within = v.get<int64_t>();
        } else {
          throw std::invalid_argument("social rules: " + what +
                                      "'within' is a distance >= 1 or \"any\"");
        }
      } else if (key == "at") {
        if (r.kind != SocialRuleKind::UndesirableState) kindError(key);
        if (v == "end")
          r.everyStep = false;
        else if (v == "every_step")
          r.everyStep = true;
        else
          throw std::invalid_argument("social rules: " + what +
                                      "'at' is \"end\" or \"every_step\"");
      } else {
        throw std::invalid_argument("social rules: " + what + "unknown setting '" + key + "'");
      }
    }
  }
  return rules;
}

void addRequestRules(ModelInput& input, const json& o) {
  if (!o.is_object() || !o.contains("add")) return;
  const json& add = o["add"];
  std::vector<std::string> texts;
  if (add.is_string()) {
    texts.push_back(add.get<std::string>());
  } else if (add.is_array()) {
    for (const json& t : add) {
      if (!t.is_string()) throw std::invalid_argument("social rules: 'add' takes rule texts");
      texts.push_back(t.get<std::string>());
    }
  } else {
    throw std::invalid_argument("social rules: 'add' takes a rule text or a list of them");
  }
  for (size_t i = 0; i < texts.size(); ++i)
    input.socialRules.push_back({"request rules " + std::to_string(i + 1), texts[i]});
}

// ------------------------------------------------------------------ partial plans

// The measures of the current partial plan, one level per action, undone on backtracking.
// For the links and the schedule (intricacy, wasted time) the prefix is replayed on a private
// state with an AccessLog, and the orderings are derived as analysePlan does: the last writer
// of each (attribute, entity) pair, its readers since, the previous action of each agent. The
// new action's direct predecessors P are known; p in P is kept in the transitive reduction
// iff no other q in P has p among its ancestors (ancestor sets are bitsets).
struct SocialRulesJudge::Prefix {
  Prefix(const Model& m, const State& initial, const std::vector<SocialRule>& rules)
      : model(m), R(rules.size()), active(rules.size(), 0), replay(initial), ev(m, replay) {
    selected.resize(R);
    for (size_t r = 0; r < R; ++r) {
      active[r] = rules[r].enabled && judgedOnPrefixes(rules[r]);
      if (active[r] && rules[r].kind == SocialRuleKind::WastedTime)
        selected[r] = selectedAgents(m, rules[r].agents);
      any = any || active[r];
      team = team || (active[r] && (rules[r].kind == SocialRuleKind::Intricacy ||
                                    rules[r].kind == SocialRuleKind::WastedTime));
    }
    size_t product = m.attributes.size() * m.entities.size();
    if (product <= (size_t(1) << 22)) densePairs.assign(product, kNone);
    lastAction.assign(m.entities.size(), kNone);
    lastEnd.assign(m.entities.size(), -1.0);
    gaps.assign(m.entities.size(), 0.0);
    agentBegin.push_back(0);
    ev.log = &log;
  }

  struct Level {
    size_t replayMark, undoMark, readerMark;
    uint32_t action;
    uint64_t hash;
    double penalty;
  };
  enum What : uint8_t { LastWriter, ReadersHead, LastAction, LastEnd, Gaps };
  struct Undo {
    What what;
    uint32_t index;
    uint64_t old;
  };

  const Model& model;
  const size_t R;                               // rules
  std::vector<char> active;                     // enabled and judged on prefixes
  bool any = false;                             // some rule is active
  bool team = false;                            // some active rule needs the links or the schedule
  std::vector<std::vector<EntityId>> selected;  // wasted time: the agents of each rule
  std::vector<Level> levels;
  std::vector<double> values;        // levels x rules: cumulative measures
  std::vector<uint32_t> violations;  // levels x rules
  // Replay.
  State replay;
  Evaluator ev;
  AccessLog log;
  std::vector<Value> frame;
  std::vector<AccessLog::Access> reads, writes;
  // Per action of the prefix.
  std::vector<uint32_t> agentBegin;
  std::vector<EntityId> agentList;
  std::vector<double> end;
  std::vector<size_t> ancBegin;
  std::vector<uint64_t> anc;
  // Per (attribute, entity) pair and per agent, undone through `undo`.
  std::vector<uint32_t> densePairs;
  std::unordered_map<uint64_t, uint32_t> sparsePairs;
  std::vector<uint32_t> lastWriter, readersHead;
  std::vector<std::pair<uint32_t, uint32_t>> readerNodes;  // (action, next)
  std::vector<uint32_t> lastAction;
  std::vector<double> lastEnd, gaps;
  std::vector<Undo> undo;
  // Scratch.
  std::vector<std::pair<uint32_t, bool>> preds;
  std::vector<uint64_t> unionBits;
  std::vector<Value> condFrame;
  std::vector<StepRef> stepRefs;

  std::span<const EntityId> agentsOfAction(uint32_t i) const {
    return {agentList.data() + agentBegin[i], agentBegin[i + 1] - agentBegin[i]};
  }

  uint32_t pairId(const AccessLog::Access& a) {
    uint64_t key = uint64_t(a.attr) * model.entities.size() + a.entity;
    uint32_t& slot =
        densePairs.empty() ? sparsePairs.try_emplace(key, kNone).first->second : densePairs[key];
    if (slot == kNone) {
      slot = static_cast<uint32_t>(lastWriter.size());
      lastWriter.push_back(kNone);
      readersHead.push_back(kNone);
    }
    return slot;
  }

  void set(What what, uint32_t index, uint32_t value) {
    std::vector<uint32_t>& v = what == LastWriter    ? lastWriter
                               : what == ReadersHead ? readersHead
                                                     : lastAction;
    undo.push_back({what, index, v[index]});
    v[index] = value;
  }
  void setDouble(What what, uint32_t index, double value) {
    std::vector<double>& v = what == LastEnd ? lastEnd : gaps;
    undo.push_back({what, index, std::bit_cast<uint64_t>(v[index])});
    v[index] = value;
  }

  void pop() {
    const Level l = levels.back();
    levels.pop_back();
    values.resize(values.size() - R);
    violations.resize(violations.size() - R);
    if (!team) return;
    replay.undoTo(l.replayMark);
    while (undo.size() > l.undoMark) {
      const Undo& u = undo.back();
      switch (u.what) {
        case LastWriter:
          lastWriter[u.index] = static_cast<uint32_t>(u.old);
          break;
        case ReadersHead:
          readersHead[u.index] = static_cast<uint32_t>(u.old);
          break;
        case LastAction:
          lastAction[u.index] = static_cast<uint32_t>(u.old);
          break;
        case LastEnd:
          lastEnd[u.index] = std::bit_cast<double>(u.old);
          break;
        case Gaps:
          gaps[u.index] = std::bit_cast<double>(u.old);
          break;
      }
      undo.pop_back();
    }
    readerNodes.resize(l.readerMark);
    const size_t k = levels.size();
    agentBegin.resize(k + 1);
    agentList.resize(agentBegin[k]);
    end.resize(k);
    anc.resize(ancBegin[k]);
    ancBegin.resize(k);
  }

  // Appends action k (the last of the prefix): streams, orderings, links, schedule. Adds the
  // new links counted by each intricacy rule to `row`.
  void addTeam(uint32_t k, const StepView& step, const std::vector<SocialRule>& rules,
               double* row) {
    const ActionSchema& schema = model.actions[step.action];
    // Agents.
    for (uint32_t p : schema.agentParams) {
      if (p >= step.args.size() || step.args[p] == kNull) continue;
      auto e = static_cast<EntityId>(step.args[p]);
      if (!contains(std::span<const EntityId>(agentList.data() + agentBegin[k],
                                              agentList.size() - agentBegin[k]),
                    e))
        agentList.push_back(e);
    }
    agentBegin.push_back(static_cast<uint32_t>(agentList.size()));
    std::span<const EntityId> agents = agentsOfAction(k);
    // Replay, for the exact reads and writes.
    frame.assign(std::max<size_t>(schema.frameSize, step.args.size()), kNull);
    std::copy(step.args.begin(), step.args.end(), frame.begin());
    log.clear();
    ev.test(schema.precondition, frame.data());
    ev.number(schema.cost, frame.data(), 1.0);
    ev.number(schema.duration, frame.data(), 1.0);
    ev.applyEffects(schema.effectsBegin, schema.effectsEnd, frame.data());
    auto dynamicOnly = [this](std::vector<AccessLog::Access>& v) {
      std::erase_if(
          v, [this](const AccessLog::Access& a) { return model.attributes[a.attr].isStatic; });
      std::sort(v.begin(), v.end(), [](const auto& a, const auto& b) {
        return a.attr != b.attr ? a.attr < b.attr : a.entity < b.entity;
      });
      v.erase(std::unique(v.begin(), v.end()), v.end());
    };
    reads.swap(log.reads);
    writes.swap(log.writes);
    dynamicOnly(reads);
    dynamicOnly(writes);
    auto inList = [](const std::vector<AccessLog::Access>& v, const AccessLog::Access& a) {
      return std::binary_search(v.begin(), v.end(), a, [](const auto& x, const auto& y) {
        return x.attr != y.attr ? x.attr < y.attr : x.entity < y.entity;
      });
    };
    // Direct predecessors: data causes, then stream order.
    preds.clear();
    for (const auto& r : reads) {
      uint32_t p = pairId(r);
      if (lastWriter[p] != kNone) preds.push_back({lastWriter[p], true});
    }
    for (const auto& w : writes) {
      uint32_t p = pairId(w);
      if (lastWriter[p] != kNone && !inList(reads, w)) preds.push_back({lastWriter[p], true});
      for (uint32_t n = readersHead[p]; n != kNone; n = readerNodes[n].second)
        preds.push_back({readerNodes[n].first, true});
    }
    for (const auto& w : writes) {
      uint32_t p = pairId(w);
      set(LastWriter, p, k);
      set(ReadersHead, p, kNone);
    }
    for (const auto& r : reads) {
      if (inList(writes, r)) continue;
      uint32_t p = pairId(r);
      readerNodes.push_back({k, readersHead[p]});
      set(ReadersHead, p, static_cast<uint32_t>(readerNodes.size() - 1));
    }
    for (EntityId a : agents) {
      if (lastAction[a] != kNone) preds.push_back({lastAction[a], false});
      set(LastAction, a, k);
    }
    std::sort(preds.begin(), preds.end());
    size_t out = 0;
    for (size_t i = 0; i < preds.size(); ++i) {
      if (out > 0 && preds[out - 1].first == preds[i].first) {
        preds[out - 1].second = preds[out - 1].second || preds[i].second;
      } else {
        preds[out++] = preds[i];
      }
    }
    preds.resize(out);
    // Ancestors, and the predecessors kept by the reduction.
    const size_t words = (size_t(k) + 63) / 64;
    unionBits.assign(words, 0);
    for (const auto& [p, data] : preds) {
      const size_t pw = (size_t(p) + 63) / 64;
      for (size_t w = 0; w < pw; ++w) unionBits[w] |= anc[ancBegin[p] + w];
    }
    ancBegin.push_back(anc.size());
    anc.insert(anc.end(), unionBits.begin(), unionBits.end());
    for (const auto& [p, data] : preds) {
      anc[ancBegin[k] + p / 64] |= uint64_t(1) << (p % 64);
      if (!data || (unionBits[p / 64] >> (p % 64) & 1)) continue;
      for (size_t r = 0; r < R; ++r)
        if (active[r] && rules[r].kind == SocialRuleKind::Intricacy &&
            linkCounts(model, rules[r], agentsOfAction(p), agents))
          row[r] += 1;
    }
    // Earliest start, and the agents' gaps.
    double start = 0;
    for (const auto& [p, data] : preds) start = std::max(start, end[p]);
    end.push_back(start + std::max(0.0, step.duration));
    for (EntityId a : agents) {
      if (lastEnd[a] >= 0) setDouble(Gaps, a, gaps[a] + (start - lastEnd[a]));
      setDouble(LastEnd, a, end[k]);
    }
  }
};

// ------------------------------------------------------------------ the judge

SocialRulesJudge::SocialRulesJudge(const Model& model, const State& initial, const json& overrides)
    : model_(model), initial_(initial), rules_(applyRuleOverrides(model, overrides)) {
  counters_.resize(rules_.size());
  if (overrides.is_object() && overrides.contains("online"))
    online_ = overrides["online"].get<bool>();
}

SocialRulesJudge::~SocialRulesJudge() = default;

namespace {

uint64_t stepHash(const StepView& s) {
  uint64_t h = 1469598103934665603ull ^ s.action;
  for (Value v : s.args) h = (h ^ static_cast<uint64_t>(v)) * 1099511628211ull;
  return h;
}

}  // namespace

bool SocialRulesJudge::acceptPrefix(std::span<const StepView> steps, const State& state) {
  if (!online_ || steps.empty()) return true;
  if (!prefix_) prefix_ = std::make_unique<Prefix>(model_, initial_, rules_);
  Prefix& P = *prefix_;
  if (!P.any) return true;
  const size_t R = rules_.size();
  const std::vector<char>& active = P.active;
  const size_t n = steps.size();
  while (P.levels.size() >= n) P.pop();
  // Depth-first order: the levels kept describe steps[0 .. n-2]; otherwise start again
  // (`every step` states of the earlier steps are then not known: not counted).
  bool rebuild =
      P.levels.size() < n - 1 || (n >= 2 && P.levels.back().hash != stepHash(steps[n - 2]));
  if (rebuild)
    while (!P.levels.empty()) P.pop();
  P.stepRefs.resize(n);
  for (size_t i = 0; i < n; ++i) P.stepRefs[i] = {steps[i].action, steps[i].args};

  auto push = [&](uint32_t k, const State* after) {
    Prefix::Level l{P.replay.mark(), P.undo.size(),      P.readerNodes.size(),
                    steps[k].action, stepHash(steps[k]), 0};
    size_t base = P.values.size();
    P.values.resize(base + R, 0);
    P.violations.resize(base + R, 0);
    if (!P.levels.empty()) std::copy_n(P.values.begin() + (base - R), R, P.values.begin() + base);
    double* row = &P.values[base];
    uint32_t* viol = &P.violations[base];
    if (P.team) P.addTeam(k, steps[k], rules_, row);
    std::span<const StepRef> refs(P.stepRefs.data(), k + 1);
    for (size_t r = 0; r < R; ++r) {
      if (!active[r]) continue;
      const SocialRule& rule = rules_[r];
      switch (rule.kind) {
        case SocialRuleKind::UndesirableSequence: {
          SequenceMatcher m(model_, rule, refs);
          row[r] += static_cast<double>(m.countEndingAt(k));
          viol[r] = static_cast<uint32_t>(row[r]);
          break;
        }
        case SocialRuleKind::UndesirableState:
          if (after && conditionHolds(model_, rule, *after, P.condFrame)) row[r] += 1;
          viol[r] = static_cast<uint32_t>(row[r]);
          break;
        case SocialRuleKind::Intricacy:
          viol[r] = excess(row[r], rule.bound);
          break;
        case SocialRuleKind::WastedTime: {
          double sum = 0, worst = 0;
          uint32_t over = 0;
          for (EntityId a : P.selected[r]) {
            if (P.lastAction[a] == kNone) continue;  // acts later, or never
            sum += P.gaps[a];
            worst = std::max(worst, P.gaps[a]);
            if (P.gaps[a] > rule.bound + kEps) ++over;
          }
          row[r] = rule.total ? sum : worst;
          viol[r] = rule.total ? (sum > rule.bound + kEps ? 1 : 0) : over;
          break;
        }
        case SocialRuleKind::EffortBalance:
          break;
      }
      if (!rule.hard) l.penalty += rule.weight * viol[r];
    }
    P.levels.push_back(l);
  };
  for (size_t k = P.levels.size(); k + 1 < n; ++k) push(static_cast<uint32_t>(k), nullptr);
  push(static_cast<uint32_t>(n - 1), &state);

  const uint32_t* viol = &P.violations[P.violations.size() - R];
  bool reject = false;
  for (size_t r = 0; r < R; ++r)
    if (active[r] && rules_[r].hard && viol[r] > 0) {
      ++counters_[r].rejectedPrefixes;
      if (!reject) lastRejected_ = static_cast<uint32_t>(r);
      reject = true;
    }
  if (reject) ++rejectedPrefixes_;
  return !reject;
}

namespace {

void appendStep(const StepView& s, std::vector<Value>& out) {
  out.push_back(s.action);
  out.insert(out.end(), s.args.begin(), s.args.end());
}

}  // namespace

bool SocialRulesJudge::keysContinuation() const {
  if (!online_) return false;
  for (const SocialRule& r : rules_) {
    if (!r.enabled) continue;
    if (!r.hard) return false;
    if (r.kind == SocialRuleKind::UndesirableState) continue;
    if (r.kind != SocialRuleKind::UndesirableSequence || r.steps.empty()) return false;
    if (r.withinOn == kNone) continue;
    for (const PatternStepSpec& s : r.steps) {
      bool has = false;
      for (const PatternArgSpec& a : s.args)
        has = has || (a.kind == PatternArgSpec::Var && a.var == r.withinOn);
      if (!has) return false;
    }
  }
  return true;
}

// Per sequence rule of L steps `within` w: the steps a match ending later can use, in plan
// order: the last w(L-1) steps; `on` a variable, for each value, the last w(L-1) steps that
// mention it (a match's steps all mention it, and its distances count those steps only);
// within any distance, every step of an action of the pattern's first L-1 steps.
void SocialRulesJudge::appendContinuationKey(std::span<const StepView> steps,
                                             std::vector<Value>& out) const {
  std::vector<char> keep(steps.size(), 0);
  std::unordered_map<Value, int64_t> seen;
  bool byPosition = false;  // some window counts plan positions: where the steps are matters
  for (const SocialRule& r : rules_) {
    if (!r.enabled || r.kind != SocialRuleKind::UndesirableSequence) continue;
    const auto reach = static_cast<int64_t>(r.steps.size() - 1);
    if (r.within < 0) {
      for (size_t i = 0; i < steps.size(); ++i)
        for (int64_t k = 0; k < reach; ++k)
          if (steps[i].action == r.steps[static_cast<size_t>(k)].action) keep[i] = 1;
    } else if (r.withinOn == kNone) {
      byPosition = true;
      const int64_t n = std::min<int64_t>(r.within * reach, static_cast<int64_t>(steps.size()));
      for (int64_t i = 0; i < n; ++i) keep[steps.size() - 1 - static_cast<size_t>(i)] = 1;
    } else {
      // The values a match's variable can take in the past: its arguments in steps of the
      // pattern's first L-1 actions. Only their mentions count.
      seen.clear();
      for (const StepView& st : steps)
        for (int64_t k = 0; k < reach; ++k) {
          const PatternStepSpec& ps = r.steps[static_cast<size_t>(k)];
          if (st.action != ps.action || st.args.size() != ps.args.size()) continue;
          for (size_t a = 0; a < ps.args.size(); ++a)
            if (ps.args[a].kind == PatternArgSpec::Var && ps.args[a].var == r.withinOn)
              seen.emplace(st.args[a], 0);
        }
      for (size_t i = steps.size(); i-- > 0 && !seen.empty();) {
        std::span<const Value> args = steps[i].args;
        for (size_t k = 0; k < args.size(); ++k) {
          if (std::find(args.begin(), args.begin() + static_cast<std::ptrdiff_t>(k), args[k]) !=
              args.begin() + static_cast<std::ptrdiff_t>(k))
            continue;  // counted once per step
          auto it = seen.find(args[k]);
          if (it != seen.end() && it->second++ < r.within * reach) keep[i] = 1;
        }
      }
    }
  }
  for (size_t i = 0; i < steps.size(); ++i)
    if (keep[i]) {
      if (byPosition) out.push_back(static_cast<Value>(steps.size() - i));  // how far back
      appendStep(steps[i], out);
    }
}

double SocialRulesJudge::prefixPenalty() const {
  if (!online_ || !prefix_ || prefix_->levels.empty()) return 0;
  return prefix_->levels.back().penalty;
}

std::optional<double> SocialRulesJudge::judgePlan(const Plan& plan, const State& finalState) {
  std::vector<RuleScore> scores = scoreRules(plan, &finalState, /*enabledOnly=*/true);
  bool reject = false;
  double penalty = 0;
  for (size_t r = 0; r < rules_.size(); ++r) {
    if (!rules_[r].enabled) continue;
    if (rules_[r].hard && !scores[r].satisfied) {
      ++counters_[r].rejectedPlans;
      if (!reject) lastRejected_ = static_cast<uint32_t>(r);
      reject = true;
    }
    penalty += scores[r].penalty;
  }
  if (reject) {
    ++rejectedPlans_;
    return std::nullopt;
  }
  for (size_t r = 0; r < rules_.size(); ++r)
    if (scores[r].penalty > 0) ++counters_[r].penalisedPlans;
  return penalty;
}

std::vector<RuleScore> SocialRulesJudge::score(const Plan& plan, const State* finalState) const {
  return scoreRules(plan, finalState, false);
}

std::vector<RuleScore> SocialRulesJudge::scoreRules(const Plan& plan, const State* finalState,
                                                    bool enabledOnly) const {
  const Model& m = model_;
  const size_t R = rules_.size();
  std::vector<RuleScore> scores(R);
  std::vector<StepRef> steps = stepsOf(plan);
  const uint32_t n = static_cast<uint32_t>(steps.size());
  auto skip = [&](const SocialRule& r) { return enabledOnly && !r.enabled; };

  bool needTeam = false, needReplay = false;
  for (const SocialRule& r : rules_) {
    if (skip(r)) continue;
    needTeam =
        needTeam || r.kind == SocialRuleKind::WastedTime || r.kind == SocialRuleKind::Intricacy;
    needReplay = needReplay ||
                 (r.kind == SocialRuleKind::UndesirableState && (r.everyStep || !finalState)) ||
                 (r.kind == SocialRuleKind::EffortBalance && !r.effort.empty());
  }

  // Replay: effort of each action (in the state before it), states after each action.
  std::vector<std::vector<double>> effort(R);
  std::vector<std::vector<uint32_t>> stateSteps(R);
  std::vector<char> endHolds(R, 0);
  std::vector<Value> condFrame;
  {
    std::optional<State> replayState;
    std::optional<Evaluator> ev;
    if (needReplay) {
      replayState.emplace(initial_);
      ev.emplace(m, *replayState);
    }
    std::vector<Value> frame;
    for (uint32_t i = 0; i < n; ++i) {
      const PlanAction& pa = plan.actions[i];
      const ActionSchema& schema = m.actions[pa.action];
      for (size_t r = 0; r < R; ++r) {
        const SocialRule& rule = rules_[r];
        if (rule.kind != SocialRuleKind::EffortBalance || skip(rule)) continue;
        uint32_t expr = rule.effort.empty() ? kNone : rule.effort[pa.action];
        if (expr == kNone) {
          effort[r].push_back(pa.cost);
          continue;
        }
        frame.assign(std::max<size_t>(rule.effortFrame[pa.action], pa.args.size()), kNull);
        std::copy(pa.args.begin(), pa.args.end(), frame.begin());
        effort[r].push_back(ev->number(expr, frame.data(), 0));
      }
      if (!needReplay) continue;
      frame.assign(std::max<size_t>(schema.frameSize, pa.args.size()), kNull);
      std::copy(pa.args.begin(), pa.args.end(), frame.begin());
      ev->alternative = pa.alternative;
      ev->applyEffects(schema.effectsBegin, schema.effectsEnd, frame.data());
      for (size_t r = 0; r < R; ++r) {
        const SocialRule& rule = rules_[r];
        if (rule.kind == SocialRuleKind::UndesirableState && rule.everyStep && !skip(rule) &&
            conditionHolds(m, rule, *replayState, condFrame))
          stateSteps[r].push_back(i);
      }
    }
    for (size_t r = 0; r < R; ++r) {
      const SocialRule& rule = rules_[r];
      if (rule.kind != SocialRuleKind::UndesirableState || rule.everyStep || skip(rule)) continue;
      endHolds[r] = conditionHolds(m, rule, finalState ? *finalState : *replayState, condFrame);
    }
  }

  std::optional<TeamPlan> team;
  if (needTeam && n > 0) team = analysePlan(m, initial_, plan);

  std::vector<std::vector<EntityId>> agentsOfStep(n);
  for (uint32_t i = 0; i < n; ++i) agentsOf(m, steps[i], agentsOfStep[i]);

  for (size_t r = 0; r < R; ++r) {
    const SocialRule& rule = rules_[r];
    RuleScore& s = scores[r];
    if (skip(rule)) continue;
    switch (rule.kind) {
      case SocialRuleKind::UndesirableSequence: {
        SequenceMatcher matcher(m, rule, steps);
        std::vector<std::vector<uint32_t>> matches;
        uint64_t count = 0;
        for (uint32_t e = 0; e < n; ++e) count += matcher.countEndingAt(e, &matches, 20);
        std::sort(matches.begin(), matches.end());
        s.value = static_cast<double>(count);
        s.violations = static_cast<uint32_t>(count);
        s.detail["matches"] = matches;
        break;
      }
      case SocialRuleKind::UndesirableState:
        s.detail["at"] = rule.everyStep ? "every_step" : "end";
        if (rule.everyStep) {
          s.violations = static_cast<uint32_t>(stateSteps[r].size());
          s.detail["steps"] = stateSteps[r];
        } else {
          s.violations = endHolds[r] ? 1 : 0;
        }
        s.value = s.violations;
        break;
      case SocialRuleKind::Intricacy: {
        std::vector<std::pair<uint32_t, uint32_t>> edges;
        if (team)
          for (const CausalLink& l : team->links) {
            if (!edges.empty() && edges.back() == std::pair{l.from, l.to}) continue;
            if (linkCounts(m, rule, agentsOfStep[l.from], agentsOfStep[l.to]))
              edges.push_back({l.from, l.to});
          }
        s.value = static_cast<double>(edges.size());
        s.bound = rule.bound;
        s.violations = excess(s.value, s.bound);
        s.detail["links"] = edges;
        s.detail["count"] = rule.crossStreamOnly ? "cross_stream" : "synchronising";
        break;
      }
      case SocialRuleKind::WastedTime: {
        static const char* const kMeasures[] = {"waiting", "idle", "unoccupied"};
        s.detail["measure"] = kMeasures[static_cast<int>(rule.measure)];
        double makespan = team ? team->makespan : 0;
        s.bound = rule.boundIsShare ? rule.bound * makespan : rule.bound;
        if (rule.boundIsShare) {
          s.detail["makespan"] = number(makespan);
          s.detail["share"] = rule.bound;
        }
        json per = json::object();
        double sum = 0, worst = 0;
        uint32_t over = 0;
        if (team)
          for (const AgentMetrics& a : team->metrics) {
            if (!selectsAgent(m, rule.agents, a.agent)) continue;
            double v = rule.measure == TimeMeasure::Waiting ? a.waitingOnOthers
                       : rule.measure == TimeMeasure::Idle  ? a.idleInSpan
                                                            : std::max(0.0, makespan - a.busy);
            per[m.entities[a.agent].name] = number(v);
            sum += v;
            worst = std::max(worst, v);
            if (v > s.bound + kEps) ++over;
          }
        s.detail["agents"] = per;
        if (rule.total) s.detail["total"] = true;
        s.value = rule.total ? sum : worst;
        s.violations = rule.total ? (sum > s.bound + kEps ? 1 : 0) : over;
        break;
      }
      case SocialRuleKind::EffortBalance: {
        std::vector<EntityId> agents = selectedAgents(m, rule.agents);
        std::vector<double> own(agents.size(), 0), weight(agents.size(), 1);
        for (uint32_t i = 0; i < n; ++i)
          for (EntityId a : agentsOfStep[i]) {
            auto it = std::find(agents.begin(), agents.end(), a);
            if (it != agents.end()) own[it - agents.begin()] += effort[r][i];
          }
        for (size_t k = 0; k < agents.size(); ++k)
          for (const auto& [sel, w] : rule.shares)
            if (selectsAgent(m, sel, agents[k])) weight[k] = w;
        double total = 0, weights = 0;
        for (size_t k = 0; k < agents.size(); ++k) total += own[k], weights += weight[k];
        json per = json::object();
        double worst = 0;
        for (size_t k = 0; k < agents.size(); ++k) {
          double target = weights > 0 ? weight[k] / weights : 1.0 / agents.size();
          double share = total > 0 ? own[k] / total : target;
          worst = std::max(worst, std::fabs(share - target));
          per[m.entities[agents[k]].name] = {
              {"effort", number(own[k])}, {"share", share}, {"target", target}};
        }
        s.detail["agents"] = per;
        s.value = worst;
        s.bound = rule.bound;
        s.violations = worst > rule.bound + kEps ? 1 : 0;
        break;
      }
    }
    s.satisfied = s.violations == 0;
    s.penalty = rule.enabled && !rule.hard ? rule.weight * s.violations : 0;
  }
  return scores;
}

// ------------------------------------------------------------------ JSON

json socialRulesReport(const SocialRulesJudge& judge, const Plan* plan) {
  const Model& m = judge.model();
  std::vector<RuleScore> scores;
  if (plan) scores = judge.score(*plan);
  json rules = json::array();
  double total = 0;
  for (size_t r = 0; r < judge.rules().size(); ++r) {
    const SocialRule& rule = judge.rules()[r];
    const RuleCounters& c = judge.counters()[r];
    json item = {{"name", rule.name},
                 {"kind", socialRuleKindName(rule.kind)},
                 {"hard", rule.hard},
                 {"mode", rule.hard ? "hard" : "soft"},
                 {"enabled", rule.enabled},
                 {"online", judge.online() && judgedOnPrefixes(rule)},
                 {"rejected", c.rejectedPrefixes + c.rejectedPlans},
                 {"rejected_prefixes", c.rejectedPrefixes},
                 {"rejected_plans", c.rejectedPlans},
                 {"penalised_plans", c.penalisedPlans}};
    if (!rule.hard) item["weight"] = number(rule.weight);
    if (plan) {
      const RuleScore& s = scores[r];
      json score = {{"value", number(s.value)},
                    {"bound", number(s.bound)},
                    {"satisfied", s.satisfied},
                    {"violations", s.violations},
                    {"penalty", number(s.penalty)}};
      for (const auto& [k, v] : s.detail.items()) score[k] = v;
      item["score"] = score;
      item["satisfied"] = s.satisfied;
      item["penalty"] = number(s.penalty);
      total += s.penalty;
    } else {
      item["score"] = nullptr;
      item["satisfied"] = nullptr;
      item["penalty"] = nullptr;
    }
    rules.push_back(std::move(item));
  }
  json humans = json::array();
  for (EntityId h : m.humans) humans.push_back(m.entities[h].name);
  return {{"rules", rules},
          {"humans", humans},
          {"online", judge.online()},
          {"penalty", plan ? number(total) : json()},
          {"rejected_prefixes", judge.rejectedPrefixes()},
          {"rejected_plans", judge.rejectedPlans()}};
}

void addSocialRulesReport(json& planJson, const SocialRulesJudge& judge, const Plan* plan) {
  planJson["social_rules"] = socialRulesReport(judge, plan);
}

}  // namespace hatp
