#include "goal_reachability.hpp"

#include <algorithm>
#include <bit>

#include "remaining_subtasks.hpp"

namespace hatp::engine {

// Ground: no Var, Exist, Forall or Call; `attrs` gets the attributes it reads.
bool GoalReachability::groundAttrs(uint32_t e, std::vector<AttrId>& attrs, int depth) const {
  if (e == kNone || depth > 64) return false;
  const ExprNode& n = m_.exprs[e];
  switch (n.op) {
    case Op::Const:
      return true;
    case Op::Var:
    case Op::Exist:
    case Op::Forall:
    case Op::Call:
      return false;
    case Op::AtomGet:
    case Op::SetSize:
      attrs.push_back(static_cast<AttrId>(n.imm));
      return groundAttrs(n.a, attrs, depth + 1);
    case Op::SetHas:
      attrs.push_back(static_cast<AttrId>(n.imm));
      return groundAttrs(n.a, attrs, depth + 1) && groundAttrs(n.b, attrs, depth + 1);
    case Op::Neg:
    case Op::Not:
      return groundAttrs(n.a, attrs, depth + 1);
    case Op::And:
    case Op::Or:
      for (uint32_t i = 0; i < n.b; ++i)
        if (!groundAttrs(m_.lists[n.a + i], attrs, depth + 1)) return false;
      return true;
    default:
      return groundAttrs(n.a, attrs, depth + 1) && groundAttrs(n.b, attrs, depth + 1);
  }
}

bool GoalReachability::sameExpr(uint32_t x, uint32_t y, int depth) const {
  if (x == y) return true;
  if (x == kNone || y == kNone || depth > 64) return false;
  const ExprNode &a = m_.exprs[x], &b = m_.exprs[y];
  if (a.op != b.op || a.imm != b.imm) return false;
  switch (a.op) {
    case Op::Const:
      return true;
    case Op::AtomGet:
    case Op::SetSize:
    case Op::Neg:
    case Op::Not:
      return sameExpr(a.a, b.a, depth + 1);
    case Op::And:
    case Op::Or:
      if (a.b != b.b) return false;
      for (uint32_t i = 0; i < a.b; ++i)
        if (!sameExpr(m_.lists[a.a + i], m_.lists[b.a + i], depth + 1)) return false;
      return true;
    default:
      return sameExpr(a.a, b.a, depth + 1) && sameExpr(a.b, b.b, depth + 1);
  }
}

// The ground conjuncts of a precondition, as literal indices (added when new and room is left).
uint64_t GoalReachability::groundConjuncts(uint32_t pre) {
  uint64_t mask = 0;
  if (pre == kNone) return 0;
  const ExprNode& c = m_.exprs[pre];
  uint32_t count = c.op == Op::And ? c.b : 1;
  for (uint32_t i = 0; i < count; ++i) {
    uint32_t e = c.op == Op::And ? m_.lists[c.a + i] : pre;
    std::vector<AttrId> attrs;
    if (!groundAttrs(e, attrs) || attrs.empty()) continue;
    size_t k = 0;
    while (k < litExpr_.size() && !sameExpr(litExpr_[k], e)) ++k;
    if (k == litExpr_.size()) {
      if (k == 64) continue;
      litExpr_.push_back(e);
      litAttrs_.push_back(std::move(attrs));
    }
    mask |= uint64_t(1) << k;
  }
  return mask;
}

void GoalReachability::prepare() {
  if (goal_.empty() || !goal_.back().primitive) return;
  const uint32_t goalAction = goal_.back().id;
  goalLits_ = groundConjuncts(m_.actions[goalAction].precondition);
  if (!goalLits_) return;
  achieverOf_.assign(m_.actions.size(), -1);
  std::vector<uint32_t> order;  // achiever index -> action
  for (size_t done = 0; done < litExpr_.size(); ++done) {
    for (uint32_t ai = 0; ai < m_.actions.size(); ++ai) {
      if (ai == goalAction || achieverOf_[ai] >= 0) continue;
      const auto& w = m_.actions[ai].writeAttrs;
      bool writes = std::any_of(litAttrs_[done].begin(), litAttrs_[done].end(), [&](AttrId x) {
        return std::find(w.begin(), w.end(), x) != w.end();
      });
      if (!writes) continue;
      if (order.size() == 64) return;  // too many achievers: off
      achieverOf_[ai] = static_cast<int>(order.size());
      order.push_back(ai);
      achievers_.push_back({groundConjuncts(m_.actions[ai].precondition), 0});
    }
  }
  for (size_t k = 0; k < order.size(); ++k) {
    const auto& w = m_.actions[order[k]].writeAttrs;
    for (size_t l = 0; l < litExpr_.size(); ++l)
      for (AttrId x : litAttrs_[l])
        if (std::find(w.begin(), w.end(), x) != w.end()) achievers_[k].eff |= uint64_t(1) << l;
  }
  // What each compound task may run, to a fixpoint over its methods' subtasks.
  taskReach_.assign(m_.compoundTasks.size(), 0);
  for (bool changed = true; changed;) {
    changed = false;
    for (size_t t = 0; t < m_.compoundTasks.size(); ++t) {
      uint64_t r = taskReach_[t];
      for (uint32_t mi : m_.compoundTasks[t].methods)
        for (const auto& d : m_.methods[mi].decompositions)
          for (const TaskRef& ref : d.tasks) r |= refReach(ref.primitive, ref.id);
      if (r != taskReach_[t]) taskReach_[t] = r, changed = true;
    }
  }
  rootReach_.assign(goal_.size() + 1, 0);
  for (size_t i = goal_.size(); i-- > 0;)
    rootReach_[i] = rootReach_[i + 1] | refReach(goal_[i].primitive, goal_[i].id);
  prepareKeyed();
  on_ = true;
}

GoalReachability::KeyedLit GoalReachability::keyedLit(const Model& m, uint32_t e) {
  const ExprNode* n = &m.exprs[e];
  bool neg = n->op == Op::Not;
  if (neg) n = &m.exprs[n->a];
  auto constant = [&](uint32_t x) { return m.exprs[x].op == Op::Const; };
  if (n->op == Op::AtomGet && constant(n->a)) {
    const AttributeInfo& a = m.attributes[static_cast<AttrId>(n->imm)];
    if (a.isSet || a.valueType.kind != BaseKind::Bool) return {};
    return {neg ? LitKind::AtomFalse : LitKind::AtomTrue, static_cast<AttrId>(n->imm),
            m.exprs[n->a].imm, kNull};
  }
  if (n->op == Op::SetHas && constant(n->a) && constant(n->b))
    return {neg ? LitKind::SetOut : LitKind::SetIn, static_cast<AttrId>(n->imm), m.exprs[n->b].imm,
            m.exprs[n->a].imm};
  return {};
}

// An argument expression as a pattern argument: a variable below `params` is a parameter.
GoalReachability::ArgSpec GoalReachability::argSpec(uint32_t e, uint32_t params) const {
  const ExprNode& n = m_.exprs[e];
  if (n.op == Op::Var && n.a < params) return {ArgSpec::Param, n.a};
  if (n.op == Op::Const) return {ArgSpec::Const, n.imm};
  return {};
}

// Adds p unless a pattern already there covers it; past 256 patterns, p's attribute with
// any arguments instead. True when the list grew.
bool GoalReachability::addPattern(std::vector<EffPattern>& list, EffPattern p) {
  for (const EffPattern& q : list)
    if (q.kind == p.kind && q.attr == p.attr && q.obj.covers(p.obj) && q.val.covers(p.val))
      return false;
  if (list.size() >= 256) {
    p.obj = p.val = ArgSpec{};
    for (const EffPattern& q : list)
      if (q.kind == p.kind && q.attr == p.attr && q.obj.kind == ArgSpec::Any &&
          q.val.kind == ArgSpec::Any)
        return false;
  }
  list.push_back(p);
  return true;
}

// The patterns of the effects [begin, end) of action `a` on the attributes in `relevant`.
void GoalReachability::effectPatterns(const ActionSchema& a, uint32_t begin, uint32_t end,
                                      const std::vector<char>& relevant,
                                      std::vector<EffPattern>& out, int depth) const {
  if (depth > 64) return;
  auto params = static_cast<uint32_t>(a.params.size());
  for (uint32_t i = begin; i < end; ++i) {
    const EffectNode& e = m_.effects[m_.effectLists[i]];
    switch (e.op) {
      case EffOp::Assign:
      case EffOp::Add:
      case EffOp::Remove: {
        if (e.attr >= relevant.size() || !relevant[e.attr]) break;
        ArgSpec obj = argSpec(e.object, params);
        if (e.op == EffOp::Add || e.op == EffOp::Remove) {
          LitKind k = e.op == EffOp::Add ? LitKind::SetIn : LitKind::SetOut;
          addPattern(out, {k, e.attr, obj, argSpec(e.value, params)});
          break;
        }
        // A constant value makes the atom true or false; another value either.
        const ExprNode& v = m_.exprs[e.value];
        if (v.op != Op::Const || v.imm != 0) addPattern(out, {LitKind::AtomTrue, e.attr, obj, {}});
        if (v.op != Op::Const || v.imm == 0) addPattern(out, {LitKind::AtomFalse, e.attr, obj, {}});
        break;
      }
      case EffOp::If:
        effectPatterns(a, e.thenBegin, e.thenEnd, relevant, out, depth + 1);
        effectPatterns(a, e.elseBegin, e.elseEnd, relevant, out, depth + 1);
        break;
      case EffOp::Forall:  // its variable is not a parameter: any value
        effectPatterns(a, e.thenBegin, e.thenEnd, relevant, out, depth + 1);
        break;
      case EffOp::Call:  // functions read the state only
        break;
    }
  }
}

// Sets keyed_, the patterns of every action and compound task and their matches against the
// keyed literals (refs: actions, then compound tasks).
void GoalReachability::prepareKeyed() {
  keyed_.assign(litExpr_.size(), {});
  std::vector<char> relevant(m_.attributes.size(), 0);
  for (size_t l = 0; l < litExpr_.size(); ++l) {
    keyed_[l] = keyedLit(m_, litExpr_[l]);
    if (keyed_[l].kind == LitKind::None) continue;
    keyedMask_ |= uint64_t(1) << l;
    relevant[keyed_[l].attr] = 1;
  }
  // The keyed goal conjuncts past the 64 literals: tested one by one (overflowReachable).
  const uint32_t goalPre = m_.actions[goal_.back().id].precondition;
  const ExprNode& c = m_.exprs[goalPre];
  for (uint32_t i = 0, count = c.op == Op::And ? c.b : 1; i < count; ++i) {
    uint32_t e = c.op == Op::And ? m_.lists[c.a + i] : goalPre;
    KeyedLit k = keyedLit(m_, e);
    std::vector<AttrId> attrs;
    if (k.kind == LitKind::None || !groundAttrs(e, attrs)) continue;
    if (std::any_of(litExpr_.begin(), litExpr_.end(), [&](uint32_t x) { return sameExpr(x, e); }))
      continue;
    overflow_.push_back({k, e, -1});
    relevant[k.attr] = 1;
  }
  if (!(keyedMask_ & goalLits_) && overflow_.empty()) return;
  const size_t actions = m_.actions.size();
  std::vector<std::vector<EffPattern>>& pats = keyedPats_;
  pats.assign(actions + m_.compoundTasks.size(), {});
  for (size_t ai = 0; ai < actions; ++ai) {
    const ActionSchema& a = m_.actions[ai];
    effectPatterns(a, a.effectsBegin, a.effectsEnd, relevant, pats[ai]);
  }
  std::vector<ArgSpec> specs;
  for (bool changed = true; changed;) {
    changed = false;
    for (size_t t = 0; t < m_.compoundTasks.size(); ++t) {
      const uint32_t arity = m_.compoundTasks[t].arity;
      for (uint32_t mi : m_.compoundTasks[t].methods)
        for (const auto& d : m_.methods[mi].decompositions)
          for (const TaskRef& ref : d.tasks) {
            specs.clear();
            for (uint32_t k = 0; k < ref.argsCount; ++k)
              specs.push_back(argSpec(m_.lists[ref.argsBegin + k], arity));
            auto subst = [&](ArgSpec s) {
              if (s.kind != ArgSpec::Param) return s;
              return static_cast<size_t>(s.v) < specs.size() ? specs[s.v] : ArgSpec{};
            };
            const size_t from = ref.primitive ? ref.id : actions + ref.id;
            // By index: `from` may be this task (recursion), whose list grows.
            for (size_t k = 0; k < pats[from].size(); ++k) {
              EffPattern p = pats[from][k];
              p.obj = subst(p.obj);
              p.val = subst(p.val);
              changed |= addPattern(pats[actions + t], p);
            }
          }
    }
  }
  prodAlways_.assign(pats.size(), 0);
  prodMatch_.assign(pats.size(), {});
  for (size_t r = 0; r < pats.size(); ++r) {
    for (const EffPattern& p : pats[r])
      for (uint32_t l = 0; l < keyed_.size(); ++l) {
        const KeyedLit& k = keyed_[l];
        if (k.kind != p.kind || k.attr != p.attr) continue;
        bool set = k.kind == LitKind::SetIn || k.kind == LitKind::SetOut;
        if (p.obj.kind == ArgSpec::Const && p.obj.v != k.obj) continue;
        if (set && p.val.kind == ArgSpec::Const && p.val.v != k.val) continue;
        int32_t objParam = p.obj.kind == ArgSpec::Param ? static_cast<int32_t>(p.obj.v) : -1;
        int32_t valParam = set && p.val.kind == ArgSpec::Param ? static_cast<int32_t>(p.val.v) : -1;
        if (objParam < 0 && valParam < 0)
          prodAlways_[r] |= uint64_t(1) << l;
        else
          prodMatch_[r].push_back({l, objParam, valParam});
      }
    std::erase_if(prodMatch_[r], [&](const ProdMatch& x) { return prodAlways_[r] >> x.lit & 1; });
  }
  rootProd_.assign(goal_.size() + 1, 0);
  for (size_t i = goal_.size(); i-- > 0;) {
    const GoalTask& g = goal_[i];
    auto argc = static_cast<uint32_t>(g.args.size());
    rootProd_[i] =
        rootProd_[i + 1] | groundProd(g.primitive ? g.id : actions + g.id,
                                      [&](uint32_t k) { return k < argc ? g.args[k] : kNull; });
    for (OverflowLit& o : overflow_)
      if (o.lastRoot < 0 && producesLit(g.primitive ? g.id : actions + g.id, o.lit,
                                        [&](uint32_t k) { return k < argc ? g.args[k] : kNull; }))
        o.lastRoot = static_cast<int64_t>(i);
  }
  for (OverflowLit& o : overflow_) {
    KeyedLit opposite = o.lit;
    switch (o.lit.kind) {
      case LitKind::SetIn:
        opposite.kind = LitKind::SetOut;
        break;
      case LitKind::SetOut:
        opposite.kind = LitKind::SetIn;
        break;
      case LitKind::AtomTrue:
        opposite.kind = LitKind::AtomFalse;
        break;
      default:
        opposite.kind = LitKind::AtomTrue;
    }
    o.permanent = true;
    for (size_t ai = 0; ai < actions && o.permanent; ++ai)
      if (producesLit(ai, opposite, [](uint32_t) { return kNull; })) o.permanent = false;
  }
  // Those nothing deletes first, then by the last goal task that may add them.
  std::stable_sort(overflow_.begin(), overflow_.end(),
                   [](const OverflowLit& x, const OverflowLit& y) {
                     if (x.permanent != y.permanent) return x.permanent;
                     return x.lastRoot < y.lastRoot;
                   });
  permanent_ = static_cast<size_t>(std::count_if(overflow_.begin(), overflow_.end(),
                                                 [](const OverflowLit& o) { return o.permanent; }));
  keyedOn_ = (keyedMask_ & goalLits_) != 0;
}

// Whether ground task `ref` may add keyed literal l.
template <class ArgAt>
inline bool GoalReachability::producesLit(size_t ref, const KeyedLit& l, ArgAt argAt) const {
  auto fits = [&](const ArgSpec& s, Value v) {
    if (s.kind == ArgSpec::Any) return true;
    if (s.kind == ArgSpec::Const) return s.v == v;
    Value a = argAt(static_cast<uint32_t>(s.v));
    return a == kNull || a == v;
  };
  bool set = l.kind == LitKind::SetIn || l.kind == LitKind::SetOut;
  for (const EffPattern& p : keyedPats_[ref])
    if (p.kind == l.kind && p.attr == l.attr && fits(p.obj, l.obj) && (!set || fits(p.val, l.val)))
      return true;
  return false;
}

// The keyed goal conjuncts past the 64 literals, false now: each needs a remaining ground task
// that may add it. Those a goal task at or after the root's next one may add pass at once
// (overflow_ is sorted by the last goal task that may add them); for the others, the task
// and the bodies of the continuation above the root are searched.
inline bool GoalReachability::overflowReachable(uint32_t compound, uint32_t args, uint32_t argc,
                                                uint32_t cont) {
  // Off once it has tested 2^16 literals per prune plus one (skipping a test is sound): one
  // recursive task that may add every literal leaves all of them to test at each expansion.
  if (overflowTests_ > ((overflowPrunes_ + 1) << 16)) return true;
  int64_t next = static_cast<int64_t>(goal_.size());
  for (uint32_t j = cont; j != kNone; j = agenda_[j].next)
    if (!agenda_[j].body) {
      next = static_cast<int64_t>(agenda_[j].done);
      break;
    }
  const size_t actions = m_.actions.size();
  // A remaining ground task that may add l: the task, or a subtask of a body above the root.
  auto hasAdder = [&](const KeyedLit& l) {
    if (producesLit(actions + compound, l,
                    [&](uint32_t i) { return i < argc ? values_[args + i] : kNull; }))
      return true;
    for (uint32_t j = cont; j != kNone && agenda_[j].body; j = agenda_[j].next) {
      const Agenda& a = agenda_[j];
      auto produces = [&](const TaskRef& t) {
        return producesLit(t.primitive ? t.id : actions + t.id, l, [&](uint32_t i) -> Value {
          if (i >= t.argsCount) return kNull;
          const ExprNode& n = m_.exprs[m_.lists[t.argsBegin + i]];
          if (n.op == Op::Var) return values_[a.env + n.a];
          return n.op == Op::Const ? n.imm : kNull;
        });
      };
      if (!forEachRemainingSubtask(*a.body, a.done, SubtaskOrder::Any,
                                   [&](uint32_t t) { return !produces(a.body->tasks[t]); }))
        return true;
    }
    return false;
  };
  Value none[1] = {kNull};
  // The literals nothing deletes (overflow_[0, permanent_)): the first permSeen_ were all
  // true after the first permAt_ steps, the last of serial permSerial_; while those steps are
  // still the plan's prefix, they still are.
  const auto steps = static_cast<uint32_t>(steps_.size());
  size_t k = 0;
  if (permSeen_ > 0 && permAt_ <= steps &&
      (permAt_ == 0 || steps_[permAt_ - 1].serial == permSerial_))
    k = permSeen_;
  else
    permSeen_ = 0;
  for (; k < permanent_ && overflow_[k].lastRoot < next; ++k) {
    ++overflowTests_;
    if (eval_.test(overflow_[k].expr, none)) {
      if (k == permSeen_) {
        permSeen_ = k + 1;
        permAt_ = steps;
        permSerial_ = steps ? steps_[steps - 1].serial : 0;
      }
      continue;
    }
    if (!hasAdder(overflow_[k].lit)) return ++overflowPrunes_, false;
  }
  for (k = permanent_; k < overflow_.size() && overflow_[k].lastRoot < next; ++k) {
    ++overflowTests_;
    if (!eval_.test(overflow_[k].expr, none) && !hasAdder(overflow_[k].lit))
      return ++overflowPrunes_, false;
  }
  return true;
}

// The keyed literals ground task `ref` may add; argAt(k) is its argument k (kNull: unknown).
template <class ArgAt>
inline uint64_t GoalReachability::groundProd(size_t ref, ArgAt argAt) const {
  uint64_t m = prodAlways_[ref];
  for (const ProdMatch& x : prodMatch_[ref]) {
    if (m >> x.lit & 1) continue;
    const KeyedLit& k = keyed_[x.lit];
    if (x.objParam >= 0) {
      Value v = argAt(static_cast<uint32_t>(x.objParam));
      if (v != kNull && v != k.obj) continue;
    }
    if (x.valParam >= 0) {
      Value v = argAt(static_cast<uint32_t>(x.valParam));
      if (v != kNull && v != k.val) continue;
    }
    m |= uint64_t(1) << x.lit;
  }
  return m;
}

// Subtask t of the body of agenda entry a, its arguments from the entry's frame (a variable
// or a constant; another expression, evaluated when the task starts: unknown).
inline uint64_t GoalReachability::subtaskProd(const Agenda& a, const TaskRef& t) const {
  return groundProd(t.primitive ? t.id : m_.actions.size() + t.id, [&](uint32_t k) -> Value {
    if (k >= t.argsCount) return kNull;
    const ExprNode& n = m_.exprs[m_.lists[t.argsBegin + k]];
    if (n.op == Op::Var) return values_[a.env + n.a];
    return n.op == Op::Const ? n.imm : kNull;
  });
}

// The keyed literals the remaining network from agenda entry i may add. Memoised.
inline uint64_t GoalReachability::agendaProd(uint32_t i) {
  return agendaUnion(i, &Memo::prod, &Memo::prodKnown, rootProd_,
                     [this](const Agenda& a, const TaskRef& t) { return subtaskProd(a, t); });
}

inline uint64_t GoalReachability::refReach(bool primitive, uint32_t id) const {
  if (!primitive) return taskReach_[id];
  return achieverOf_[id] >= 0 ? uint64_t(1) << achieverOf_[id] : 0;
}

// The achievers the remaining network from agenda entry i may run. Memoised.
inline uint64_t GoalReachability::agendaReach(uint32_t i) {
  return agendaUnion(
      i, &Memo::reach, &Memo::reachKnown, rootReach_,
      [this](const Agenda&, const TaskRef& t) { return refReach(t.primitive, t.id); });
}

// The union of `ofTask` over the subtasks still to run from agenda entry i on, the root's
// remaining goal tasks read from `root`; memoised per entry in memo_ (immutable entries:
// computed once each, from the first known one on).
template <class OfTask>
inline uint64_t GoalReachability::agendaUnion(uint32_t i, uint64_t Memo::*memo, bool Memo::*known,
                                              const std::vector<uint64_t>& root, OfTask ofTask) {
  // Plain pointers: the stores to the memo cannot move the vectors.
  const Agenda* agenda = agenda_.data();
  Memo* memos = memo_.data();
  chain_.clear();
  for (uint32_t j = i; j != kNone && !(memos[j].*known); j = agenda[j].next) chain_.push_back(j);
  if (chain_.empty()) return i == kNone ? 0 : memos[i].*memo;
  uint32_t after = agenda[chain_.back()].next;
  uint64_t r = after == kNone ? 0 : memos[after].*memo;
  for (size_t k = chain_.size(); k-- > 0;) {
    const Agenda& a = agenda[chain_[k]];
    if (!a.body) {
      r |= root[std::min<size_t>(a.done, goal_.size())];
    } else {
      forEachRemainingSubtask(*a.body, a.done, SubtaskOrder::Any,
                              [&](uint32_t t) { r |= ofTask(a, a.body->tasks[t]); });
    }
    memos[chain_[k]].*memo = r;
    memos[chain_[k]].*known = true;
  }
  return r;
}

// Whether the goal literals can all hold after the compound task (achievers `first`) and the
// network from agenda entry `cont`: first with the achievers of both in any order (deletes
// not counted), then, when that passes, in the network's order: the literals the next
// subtask's achievers may add from those that hold after the previous ones (the first 64
// subtasks one by one, the rest together). Both relax the real runs: a failure is a proof.
// Before them, the keyed literals (argument-aware): one false now that neither the task (its
// arguments `args`) nor the network may add fails at once, and the closures add only keyed
// literals that some remaining ground task may add.
bool GoalReachability::reachable(uint32_t compound, uint32_t args, uint32_t argc, uint32_t cont) {
  // Entries pushed since the last test are unknown (truncate() cut the stale ones).
  if (known_ < agenda_.size()) {
    if (memo_.size() < agenda_.size()) memo_.resize(std::max(agenda_.size(), 2 * memo_.size()));
    std::fill(memo_.begin() + static_cast<std::ptrdiff_t>(known_),
              memo_.begin() + static_cast<std::ptrdiff_t>(agenda_.size()), Memo{});
    known_ = agenda_.size();
  }
  if (!overflow_.empty() && !overflowReachable(compound, args, argc, cont)) return false;
  Value none[1] = {kNull};
  uint64_t now = 0;
  for (uint64_t g = goalLits_; g; g &= g - 1) {
    auto l = static_cast<uint32_t>(std::countr_zero(g));
    if (eval_.test(litExpr_[l], none)) now |= uint64_t(1) << l;
  }
  if ((goalLits_ & ~now) == 0) return true;
  // A keyed literal false now becomes true only if a remaining ground task may add it.
  uint64_t allow = ~uint64_t(0);
  if (keyedOn_) {
    uint64_t prod = agendaProd(cont) | groundProd(m_.actions.size() + compound, [&](uint32_t k) {
                      return k < argc ? values_[args + k] : kNull;
                    });
    allow = prod | ~keyedMask_;
    if ((goalLits_ & ~now & ~allow) != 0) return false;
  }
  for (uint64_t l = 0; l < litExpr_.size(); ++l)
    if (!(goalLits_ >> l & 1) && eval_.test(litExpr_[l], none)) now |= uint64_t(1) << l;
  const uint64_t first = taskReach_[compound];
  if ((goalLits_ & ~closure(now, first | agendaReach(cont), allow)) != 0) return false;
  uint64_t holds = closure(now, first, allow);
  int steps = 0;
  auto add = [&](uint64_t reach) {
    holds = closure(holds, reach, allow);
    return (goalLits_ & ~holds) == 0;
  };
  for (uint32_t j = cont; j != kNone; j = agenda_[j].next) {
    const Agenda& a = agenda_[j];
    if (steps >= 64) return add(agendaReach(j));
    if (!a.body) {
      for (size_t t = a.done; t < goal_.size(); ++t, ++steps) {
        if (steps >= 64) return add(rootReach_[t]);
        if (add(refReach(goal_[t].primitive, goal_[t].id))) return true;
      }
      continue;
    }
    const DecompositionSchema& d = *a.body;
    if (!d.sequential && !d.totallyOrdered) {  // a partial order: its open tasks as one step
      uint64_t r = 0;
      forEachRemainingSubtask(d, a.done, SubtaskOrder::Any, [&](uint32_t i) {
        r |= refReach(d.tasks[i].primitive, d.tasks[i].id);
      });
      ++steps;
      if (add(r)) return true;
      continue;
    }
    // A sequential body counts against the 64 steps inside, a totally ordered one (at most
    // 64 subtasks) as a whole.
    bool reached = false;
    forEachRemainingSubtask(d, a.done, SubtaskOrder::Execution, [&](uint32_t i) {
      if (d.sequential && steps >= 64) return false;
      ++steps;
      reached = add(refReach(d.tasks[i].primitive, d.tasks[i].id));
      return !reached;
    });
    if (reached) return true;
    if (d.sequential && steps >= 64) return add(agendaReach(j));
  }
  return (goalLits_ & ~holds) == 0;
}

// The literals that may hold once the achievers in `reach` have run, in any order, from
// `holds` (deletes not counted); they add only literals in `allow`.
inline uint64_t GoalReachability::closure(uint64_t holds, uint64_t reach, uint64_t allow) const {
  for (bool changed = true; changed;) {
    changed = false;
    for (uint64_t r = reach; r; r &= r - 1) {
      const Achiever& a = achievers_[std::countr_zero(r)];
      uint64_t eff = a.eff & allow;
      if ((a.pre & ~holds) == 0 && (eff & ~holds) != 0) holds |= eff, changed = true;
    }
  }
  return holds;
}

}  // namespace hatp::engine
