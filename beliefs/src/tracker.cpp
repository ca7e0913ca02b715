#include "hatp/beliefs/tracker.hpp"

#include <algorithm>
#include <array>
#include <bit>

namespace hatp::beliefs {
namespace {

constexpr int kMaxCallDepth = 64;
constexpr uint32_t kMaxFunctionFrame = 64;

bool isNumber(const ExprNode& n) {
  return n.type.kind == BaseKind::Number;
}

bool setUnknown(std::span<const Value> s) {
  return !s.empty() && s.front() == kUnknown;
}

// Makes `target`'s (attr, entity) equal to `source`'s, through target's trail.
void copyFact(const Model& m, const State& source, State& target, AttrId attr, EntityId entity,
              std::vector<Value>& scratch) {
  if (!m.attributes[attr].isSet) {
    target.assign(attr, entity, source.atom(attr, entity));
    return;
  }
  auto want = source.set(attr, entity);
  auto have = target.set(attr, entity);
  scratch.assign(have.begin(), have.end());
  for (Value v : scratch)
    if (!std::binary_search(want.begin(), want.end(), v)) target.erase(attr, entity, v);
  for (Value v : want) target.insert(attr, entity, v);
}

}  // namespace

// ------------------------------------------------------------ three-valued evaluation
Value BeliefEvaluator::eval(uint32_t index, Value* frame) {
  const ExprNode& n = m_.exprs[index];
  switch (n.op) {
    case Op::Const:
      return n.imm;
    case Op::Var:
      return frame[n.a];
    case Op::AtomGet: {
      Value obj = eval(n.a, frame);
      if (obj == kUnknown) return kUnknown;
      if (obj == kNull) return kNull;
      auto attr = static_cast<AttrId>(n.imm);
      if (reads) reads->push_back({attr, static_cast<EntityId>(obj)});
      return belief_.atom(attr, static_cast<EntityId>(obj));
    }
    case Op::SetHas: {
      Value elem = eval(n.a, frame);
      Value obj = eval(n.b, frame);
      if (obj == kUnknown) return kUnknown;
      if (obj == kNull) return 0;
      auto attr = static_cast<AttrId>(n.imm);
      if (reads) reads->push_back({attr, static_cast<EntityId>(obj)});
      auto s = belief_.set(attr, static_cast<EntityId>(obj));
      if (setUnknown(s) || elem == kUnknown) return kUnknown;
      return std::binary_search(s.begin(), s.end(), elem) ? 1 : 0;
    }
    case Op::SetSize: {
      Value obj = eval(n.a, frame);
      if (obj == kUnknown) return kUnknown;
      if (obj == kNull) return 0;
      auto attr = static_cast<AttrId>(n.imm);
      if (reads) reads->push_back({attr, static_cast<EntityId>(obj)});
      auto s = belief_.set(attr, static_cast<EntityId>(obj));
      if (setUnknown(s)) return kUnknown;
      return static_cast<Value>(s.size());
    }
    case Op::Eq:
    case Op::Ne: {
      const ExprNode& l = m_.exprs[n.a];
      const ExprNode& r = m_.exprs[n.b];
      Value a = eval(n.a, frame), b = eval(n.b, frame);
      if (a == kUnknown || b == kUnknown) return kUnknown;
      bool eq = isNumber(l) || isNumber(r)
                    ? valueAsDouble(l.type.kind, a) == valueAsDouble(r.type.kind, b)
                    : a == b;
      return (n.op == Op::Eq) == eq ? 1 : 0;
    }
    case Op::Lt:
    case Op::Le:
    case Op::Gt:
    case Op::Ge: {
      const ExprNode& l = m_.exprs[n.a];
      const ExprNode& r = m_.exprs[n.b];
      Value av = eval(n.a, frame), bv = eval(n.b, frame);
      if (av == kUnknown || bv == kUnknown) return kUnknown;
      if (av == kNull || bv == kNull) return 0;
      return compareNumbers(n.op, valueAsDouble(l.type.kind, av), valueAsDouble(r.type.kind, bv));
    }
    case Op::Add:
    case Op::Sub:
    case Op::Mul:
    case Op::Div:
    case Op::Mod: {
      const ExprNode& l = m_.exprs[n.a];
      const ExprNode& r = m_.exprs[n.b];
      Value av = eval(n.a, frame), bv = eval(n.b, frame);
      // What the world would reject as a run-time error is, in a belief, merely not known.
      if (av == kUnknown || bv == kUnknown || av == kNull || bv == kNull) return kUnknown;
      if (isNumber(n)) {
        double a = valueAsDouble(l.type.kind, av), b = valueAsDouble(r.type.kind, bv);
        switch (n.op) {
          case Op::Add:
            return doubleAsValue(a + b);
          case Op::Sub:
            return doubleAsValue(a - b);
          case Op::Mul:
            return doubleAsValue(a * b);
          case Op::Div:
            return b == 0 ? kUnknown : doubleAsValue(a / b);
          default:
            return kUnknown;
        }
      }
      auto ua = static_cast<uint64_t>(av), ub = static_cast<uint64_t>(bv);
      switch (n.op) {
        case Op::Add:
          return static_cast<Value>(ua + ub);
        case Op::Sub:
          return static_cast<Value>(ua - ub);
        case Op::Mul:
          return static_cast<Value>(ua * ub);
        case Op::Div:
          if (bv == 0) return kUnknown;
          if (bv == -1) return static_cast<Value>(0 - ua);
          return av / bv;
        default:
          if (bv == 0) return kUnknown;
          if (bv == -1) return 0;
          return av % bv;
      }
    }
    case Op::Neg: {
      Value v = eval(n.a, frame);
      if (v == kUnknown || v == kNull) return kUnknown;
      if (isNumber(n)) return doubleAsValue(-std::bit_cast<double>(v));
      return static_cast<Value>(0 - static_cast<uint64_t>(v));
    }
    case Op::And: {
      Value result = 1;
      for (uint32_t i = 0; i < n.b; ++i) {
        Value v = eval(m_.lists[n.a + i], frame);
        if (v == kUnknown) {
          result = kUnknown;
        } else if (!v) {
          return 0;
        }
      }
      return result;
    }
    case Op::Or: {
      Value result = 0;
      for (uint32_t i = 0; i < n.b; ++i) {
        Value v = eval(m_.lists[n.a + i], frame);
        if (v == kUnknown) {
          result = kUnknown;
        } else if (v) {
          return 1;
        }
      }
      return result;
    }
    case Op::Not: {
      Value v = eval(n.a, frame);
      return v == kUnknown ? kUnknown : (v ? 0 : 1);
    }
    case Op::Exist: {
      Value saved = frame[n.a];
      Value result = 0;
      for (EntityId e : m_.types[static_cast<TypeId>(n.imm)].members) {
        frame[n.a] = e;
        Value v = eval(n.b, frame);
        if (v == kUnknown) {
          result = kUnknown;
        } else if (v) {
          result = 1;
          break;
        }
      }
      frame[n.a] = saved;
      return result;
    }
    case Op::Forall: {
      Value saved = frame[n.a];
      Value result = 1;
      for (EntityId e : m_.types[static_cast<TypeId>(n.imm)].members) {
        frame[n.a] = e;
        Value f = n.b == kNone ? 1 : eval(n.b, frame);
        if (f == 0) continue;
        Value v = eval(n.c, frame);
        if (f == kUnknown) {
          if (v != 1) result = kUnknown;  // might be in the filter, and not surely true
        } else if (v == kUnknown) {
          result = kUnknown;
        } else if (!v) {
          result = 0;
          break;
        }
      }
      frame[n.a] = saved;
      return result;
    }
    case Op::Call: {
      const FunctionInfo& fn = m_.functions[static_cast<uint32_t>(n.imm)];
      if (depth_ >= kMaxCallDepth) return kUnknown;
      std::array<Value, kMaxFunctionFrame> local;
      local.fill(kNull);
      uint32_t argc = std::min<uint32_t>(n.b, kMaxFunctionFrame);
      for (uint32_t i = 0; i < argc; ++i) {
        local[i] = eval(m_.lists[n.a + i], frame);
        if (local[i] == kUnknown) return kUnknown;
      }
      if (fn.external) {
        FunctionResult r = fn.external->call(
            FunctionCall{m_, world_, std::span<const Value>(local.data(), argc), 0});
        switch (n.type.kind) {
          case BaseKind::Number:
            return doubleAsValue(r.number);
          case BaseKind::Bool:
            return r.number != 0 ? 1 : 0;
          default:
            return static_cast<Value>(r.number);
        }
      }
      ++depth_;
      Value v = eval(fn.body, local.data());
      --depth_;
      const ExprNode& body = m_.exprs[fn.body];
      if (n.type.kind == BaseKind::Number && body.type.kind != BaseKind::Number && v != kNull &&
          v != kUnknown)
        return doubleAsValue(static_cast<double>(v));
      return v;
    }
  }
  return kUnknown;
}

bool differs(const State& world, const State& belief, AttrId attr, EntityId entity) {
  if (!world.model().attributes[attr].isSet)
    return world.atom(attr, entity) != belief.atom(attr, entity);
  auto w = world.set(attr, entity), b = belief.set(attr, entity);
  return !std::equal(w.begin(), w.end(), b.begin(), b.end());
}

std::vector<State> initialBeliefs(const BeliefModel& bm, const State& world,
                                  const std::map<EntityId, const State*>& given) {
  const Model& m = *bm.model;
  std::vector<State> out;
  out.reserve(bm.agents.size());
  for (EntityId agent : bm.agents) {
    auto it = given.find(agent);
    out.push_back(it != given.end() && it->second ? *it->second : world);
  }
  std::vector<Value> scratch;
  for (const InitialFact& f : bm.initial) {
    if (given.count(bm.agents[f.agent])) continue;  // a session's beliefs replace the domain's
    State& s = out[f.agent];
    bool isSet = m.attributes[f.attr].isSet;
    switch (f.kind) {
      case InitialFact::Unknown:
        if (isSet) {
          scratch.assign(s.set(f.attr, f.entity).begin(), s.set(f.attr, f.entity).end());
          for (Value v : scratch) s.erase(f.attr, f.entity, v);
          s.insert(f.attr, f.entity, kUnknown);
        } else {
          s.assign(f.attr, f.entity, kUnknown);
        }
        break;
      case InitialFact::Assign:
        if (isSet) {
          scratch.assign(s.set(f.attr, f.entity).begin(), s.set(f.attr, f.entity).end());
          for (Value v : scratch) s.erase(f.attr, f.entity, v);
          for (Value v : f.elements) s.insert(f.attr, f.entity, v);
        } else {
          s.assign(f.attr, f.entity, f.value);
        }
        break;
      case InitialFact::Add:
        s.erase(f.attr, f.entity, kUnknown);
        s.insert(f.attr, f.entity, f.value);
        break;
      case InitialFact::Remove:
        s.erase(f.attr, f.entity, f.value);
        break;
    }
  }
  for (State& s : out) s.commit();
  return out;
}

// ------------------------------------------------------------ tracker
BeliefTracker::BeliefTracker(std::shared_ptr<const BeliefModel> bm, std::vector<State> beliefs)
    : m_(*bm->model), bm_(std::move(bm)), beliefs_(std::move(beliefs)) {
  beliefs_.resize(bm_->agents.size(), State(m_));
  uint32_t frame = 1;
  for (const ActionSchema& a : m_.actions) frame = std::max(frame, a.frameSize);
  frame_.assign(frame, kNull);
  marks_.reserve(beliefs_.size() * 128);
}

uint64_t BeliefTracker::participants(const StepView& step) const {
  uint64_t mask = 0;
  for (uint32_t p : m_.actions[step.action].agentParams) {
    int32_t k = bm_->tracked(step.args[p]);
    if (k >= 0) mask |= uint64_t(1) << k;
  }
  return mask;
}

bool BeliefTracker::predicate(uint32_t fn, Value a, Value b, State& world) {
  const FunctionInfo& f = m_.functions[fn];
  std::array<Value, 2> args{a, b};
  if (f.external)
    return f.external->call(FunctionCall{m_, world, std::span<const Value>(args), 0}).number != 0;
  if (f.body == kNone) return false;
  std::array<Value, kMaxFunctionFrame> local;
  local.fill(kNull);
  local[0] = a;
  local[1] = b;
  Evaluator ev(m_, world);
  Value v = ev.eval(f.body, local.data());
  return v != 0 && v != kNull;
}

// Tracked agents, other than the participants, co-present with some participant.
uint64_t BeliefTracker::observers(const StepView& step, State& world, uint64_t parts) {
  uint64_t all = beliefs_.size() == 64 ? ~uint64_t(0) : (uint64_t(1) << beliefs_.size()) - 1;
  uint64_t candidates = all & ~parts;
  if (bm_->copresence == kNone) return candidates;
  const auto& agentParams = m_.actions[step.action].agentParams;
  uint64_t mask = 0;
  for (uint64_t c = candidates; c; c &= c - 1) {
    uint32_t k = static_cast<uint32_t>(std::countr_zero(c));
    for (uint32_t p : agentParams) {
      Value who = step.args[p];
      if (who == kNull) continue;
      if (predicate(bm_->copresence, bm_->agents[k], who, world)) {
        mask |= uint64_t(1) << k;
        break;
      }
    }
  }
  return mask;
}

void BeliefTracker::learn(uint32_t agent, const State& source, AttrId attr, EntityId entity) {
  copyFact(m_, source, beliefs_[agent], attr, entity, scratch_);
}

bool BeliefTracker::believes(uint32_t agent, const StepView& step, State& world) {
  const ActionSchema& a = m_.actions[step.action];
  if (a.precondition == kNone) return true;
  std::fill(frame_.begin(), frame_.end(), kNull);
  std::copy(step.args.begin(), step.args.end(), frame_.begin());
  BeliefEvaluator ev(m_, beliefs_[agent], world);
  return ev.holds(a.precondition, frame_.data());
}

// The facts `agent` must learn for the precondition to hold in its beliefs: those it reads
// that differ from the world, found again after each correction (what is read can depend on
// what is believed). Appends them to needs_; false when learning the truth does not suffice.
bool BeliefTracker::findNeeds(uint32_t agent, const StepView& step, State& world) {
  const ActionSchema& a = m_.actions[step.action];
  State& belief = beliefs_[agent];
  size_t mark = belief.mark();
  size_t first = needs_.size();
  bool ok = false;
  for (int round = 0; round < 16; ++round) {
    std::fill(frame_.begin(), frame_.end(), kNull);
    std::copy(step.args.begin(), step.args.end(), frame_.begin());
    reads_.clear();
    BeliefEvaluator ev(m_, belief, world);
    ev.reads = &reads_;
    if (ev.holds(a.precondition, frame_.data())) {
      ok = true;
      break;
    }
    bool fixed = false;
    for (const AccessLog::Access& r : reads_) {
      if (!differs(world, belief, r.attr, r.entity)) continue;
      copyFact(m_, world, belief, r.attr, r.entity, scratch_);
      needs_.push_back({agent, r.attr, r.entity});
      fixed = true;
    }
    if (!fixed) break;
  }
  belief.undoTo(mark);
  if (!ok) needs_.resize(first);
  return ok;
}

bool BeliefTracker::canSpeak(EntityId speaker, AttrId attr, EntityId entity,
                             const State& world) const {
  int32_t k = bm_->tracked(speaker);
  return k < 0 || !differs(world, beliefs_[k], attr, entity);
}

// One proposal per agent able to tell everything needed: for each (listener, entity), the
// inform actions covering the attributes, chosen greedily by how many they cover.
void BeliefTracker::propose(State& world, ActionInsertions& insert) {
  std::sort(needs_.begin(), needs_.end(), [](const Need& x, const Need& y) {
    return std::tie(x.listener, x.entity, x.attr) < std::tie(y.listener, y.entity, y.attr);
  });
  needs_.erase(std::unique(needs_.begin(), needs_.end(),
                           [](const Need& x, const Need& y) {
                             return x.listener == y.listener && x.entity == y.entity &&
                                    x.attr == y.attr;
                           }),
               needs_.end());
  for (EntityId speaker : m_.types[m_.agentType].members) {
    bool ok = true;
    sequence_.clear();
    for (size_t i = 0; ok && i < needs_.size();) {
      size_t j = i;
      pending_.clear();
      while (j < needs_.size() && needs_[j].listener == needs_[i].listener &&
             needs_[j].entity == needs_[i].entity)
        pending_.push_back(needs_[j++].attr);
      EntityId listener = bm_->agents[needs_[i].listener], entity = needs_[i].entity;
      if (speaker == listener) {
        ok = false;
        break;
      }
      for (AttrId attr : pending_)
        if (!canSpeak(speaker, attr, entity, world)) ok = false;
      while (ok && !pending_.empty()) {
        const InformSpec* best = nullptr;
        size_t bestCount = 0;
        for (const InformSpec& spec : bm_->informs) {
          const ActionSchema& a = m_.actions[spec.action];
          auto accepts = [&](uint32_t p, EntityId e) {
            const ValueType& t = a.params[p].type;
            return t.kind == BaseKind::Entity && m_.isInstance(e, t.entityType);
          };
          if (!accepts(spec.speaker, speaker) || !accepts(spec.listener, listener) ||
              !accepts(spec.subject, entity))
            continue;
          size_t count = 0;
          for (AttrId attr : pending_)
            count += std::binary_search(spec.attrs.begin(), spec.attrs.end(), attr);
          if (count > bestCount) {
            best = &spec;
            bestCount = count;
          }
        }
        if (!best) {
          ok = false;
          break;
        }
        std::array<Value, 3> args{};
        args[best->speaker] = speaker;
        args[best->listener] = listener;
        args[best->subject] = entity;
        sequence_.push_back({best->action, args});
        std::erase_if(pending_, [&](AttrId attr) {
          return std::binary_search(best->attrs.begin(), best->attrs.end(), attr);
        });
      }
      i = j;
    }
    if (!ok || sequence_.empty()) continue;
    for (const auto& [action, args] : sequence_) insert.add(action, args);
    insert.endProposal();
    ++stats_.proposals;
  }
}

bool BeliefTracker::beforeApply(const StepView& step, State& world, ActionInsertions* insert) {
  uint64_t parts = participants(step);
  preObservers_ = observers(step, world, parts);
  // The actor acts on what it believes; co-actors of a joint action (the receiver of a
  // handover, the listener of an inform) need not know its preconditions.
  const auto& agentParams = m_.actions[step.action].agentParams;
  int32_t actor = agentParams.empty() ? -1 : bm_->tracked(step.args[agentParams[0]]);
  if (actor < 0 || believes(static_cast<uint32_t>(actor), step, world)) return true;
  uint64_t blocked = uint64_t(1) << actor;
  ++stats_.blocked;
  needs_.clear();
  bool repairable = true;
  for (uint64_t p = blocked; p; p &= p - 1) {
    uint32_t k = static_cast<uint32_t>(std::countr_zero(p));
    if (!findNeeds(k, step, world)) repairable = false;
  }
  lastBlock_ = {static_cast<uint32_t>(std::countr_zero(blocked)), kNone, kNone};
  if (!needs_.empty()) {
    lastBlock_.agent = needs_.front().listener;
    lastBlock_.attr = needs_.front().attr;
    lastBlock_.entity = needs_.front().entity;
  }
  if (insert && repairable && !needs_.empty()) propose(world, *insert);
  return false;
}

HookBlock BeliefTracker::explainBlock(const StepView& step, State& world) {
  HookBlock why;
  if (lastBlock_.agent >= beliefs_.size()) return why;
  why.agent = bm_->agents[lastBlock_.agent];
  const State& belief = beliefs_[lastBlock_.agent];
  uint32_t expr = m_.actions[step.action].precondition;
  // The conjunct that does not surely hold in the agent's beliefs (descending through ANDs).
  while (expr != kNone && m_.exprs[expr].op == Op::And) {
    const ExprNode& n = m_.exprs[expr];
    uint32_t failing = kNone;
    for (uint32_t i = 0; i < n.b && failing == kNone; ++i) {
      std::fill(frame_.begin(), frame_.end(), kNull);
      std::copy(step.args.begin(), step.args.end(), frame_.begin());
      BeliefEvaluator ev(m_, belief, world);
      if (!ev.holds(m_.lists[n.a + i], frame_.data())) failing = m_.lists[n.a + i];
    }
    if (failing == kNone) break;
    expr = failing;
  }
  why.condition = expr;
  if (lastBlock_.attr != kNone && lastBlock_.entity != kNone) {
    why.attr = lastBlock_.attr;
    why.entity = lastBlock_.entity;
    if (!m_.attributes[why.attr].isSet) {
      why.actual = world.atom(why.attr, why.entity);
      why.believed = belief.atom(why.attr, why.entity);
      why.believedUnknown = why.believed == kUnknown;
    }
  }
  return why;
}

bool BeliefTracker::afterApply(const StepView& step, State& world) {
  size_t n = beliefs_.size();
  uint64_t frame = marks_.size() / (n ? n : 1);
  for (const State& b : beliefs_) marks_.push_back(b.mark());
  world.pushUndo(this, frame);
  uint64_t parts = participants(step);
  uint64_t watchers = (preObservers_ | observers(step, world, parts)) & ~parts;
  preObservers_ = 0;
  // Participants see their action's effects; co-present agents the observable ones.
  for (const AccessLog::Access& w : step.writes) {
    for (uint64_t p = parts; p; p &= p - 1)
      learn(static_cast<uint32_t>(std::countr_zero(p)), world, w.attr, w.entity);
    if (!watchers) continue;
    for (uint32_t r : bm_->observableByAttr[w.attr]) {
      const ObservationRule& rule = bm_->observable[r];
      if (!m_.isInstance(w.entity, rule.type)) continue;
      for (uint64_t p = watchers; p; p &= p - 1) {
        uint32_t k = static_cast<uint32_t>(std::countr_zero(p));
        if (rule.predicate == kNone || predicate(rule.predicate, bm_->agents[k], w.entity, world))
          learn(k, world, w.attr, w.entity);
      }
      break;
    }
  }
  // Communication: the listener takes the speaker's beliefs (the world, for the robot).
  if (int32_t i = bm_->informByAction[step.action]; i >= 0) {
    const InformSpec& spec = bm_->informs[i];
    int32_t listener = bm_->tracked(step.args[spec.listener]);
    int32_t speaker = bm_->tracked(step.args[spec.speaker]);
    Value subject = step.args[spec.subject];
    if (listener >= 0 && subject != kNull) {
      const State& source = speaker >= 0 ? beliefs_[speaker] : world;
      for (AttrId attr : spec.attrs)
        learn(static_cast<uint32_t>(listener), source, attr, static_cast<EntityId>(subject));
    }
  }
  // Situation assessment: after acting (arriving somewhere), an agent learns the inferable
  // facts it is in a position to see.
  for (uint64_t p = parts; p; p &= p - 1) {
    uint32_t k = static_cast<uint32_t>(std::countr_zero(p));
    for (const ObservationRule& rule : bm_->inferable)
      for (EntityId e : m_.types[rule.type].members)
        if (differs(world, beliefs_[k], rule.attr, e) &&
            predicate(rule.predicate, bm_->agents[k], e, world))
          learn(k, world, rule.attr, e);
  }
  return true;
}

void BeliefTracker::undo(uint64_t token) {
  size_t n = beliefs_.size();
  size_t base = static_cast<size_t>(token) * n;
  for (size_t k = 0; k < n; ++k) beliefs_[k].undoTo(marks_[base + k]);
  marks_.resize(base);
}

}  // namespace hatp::beliefs
