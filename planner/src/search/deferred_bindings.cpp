#include "deferred_bindings.hpp"

#include <algorithm>

#include "remaining_subtasks.hpp"

namespace hatp::engine {

void DeferredBindings::prepare() {
  late_.resize(m_.methods.size());
  for (size_t mi = 0; mi < m_.methods.size(); ++mi)
    for (const auto& d : m_.methods[mi].decompositions) {
      late_[mi].emplace_back();
      analyze(d, late_[mi].back());
      for (char c : late_[mi].back().deferred) stats_.deferred += c != 0;
    }
}

void DeferredBindings::analyze(const DecompositionSchema& d, LateBindings& out) const {
  if (!d.totallyOrdered || d.bindings.empty()) return;
  for (const TaskRef& t : d.tasks)
    for (uint32_t k = 0; k < t.argsCount; ++k) {
      Op op = m_.exprs[m_.lists[t.argsBegin + k]].op;
      if (op != Op::Var && op != Op::Const) return;
    }
  // Slots another binding's condition or key reads (conservatively: any variable in them).
  std::vector<uint32_t> readSlots;
  for (const auto& b : d.bindings)
    for (uint32_t e : {b.condition, b.relation})
      if (e != kNone) collectVars(e, readSlots, 0);
  std::vector<uint32_t> order;
  forEachRemainingSubtask(d, 0, SubtaskOrder::Execution, [&](uint32_t i) { order.push_back(i); });
  out.deferred.assign(d.bindings.size(), 0);
  out.before.assign(d.tasks.size(), {});
  bool any = false;
  for (uint32_t k = 0; k < d.bindings.size(); ++k) {
    const BindingSpec& b = d.bindings[k];
    if (b.kind != BindKind::Select || b.condition != kNone || b.relation != kNone) continue;
    if (std::find(readSlots.begin(), readSlots.end(), b.slot) != readSlots.end()) continue;
    uint32_t first = kNone;
    for (uint32_t i : order) {
      const TaskRef& t = d.tasks[i];
      for (uint32_t a = 0; a < t.argsCount && first == kNone; ++a) {
        const ExprNode& n = m_.exprs[m_.lists[t.argsBegin + a]];
        if (n.op == Op::Var && n.a == b.slot) first = i;
      }
      if (first != kNone) break;
    }
    if (first == kNone) continue;
    out.deferred[k] = 1;
    out.before[first].push_back(k);
    any = true;
  }
  if (!any) out = {};
}

// The slots of every Var node under expression e (Exist and Forall slots included).
void DeferredBindings::collectVars(uint32_t e, std::vector<uint32_t>& out, int depth) const {
  if (e == kNone || depth > 1000) return;
  const ExprNode& n = m_.exprs[e];
  auto list = [&] {
    for (uint32_t i = 0; i < n.b; ++i) collectVars(m_.lists[n.a + i], out, depth + 1);
  };
  switch (n.op) {
    case Op::Const:
      return;
    case Op::Var:
      out.push_back(n.a);
      return;
    case Op::AtomGet:
    case Op::SetSize:
    case Op::Neg:
    case Op::Not:
      collectVars(n.a, out, depth + 1);
      return;
    case Op::SetHas:
    case Op::Eq:
    case Op::Ne:
    case Op::Lt:
    case Op::Le:
    case Op::Gt:
    case Op::Ge:
    case Op::Add:
    case Op::Sub:
    case Op::Mul:
    case Op::Div:
    case Op::Mod:
      collectVars(n.a, out, depth + 1);
      collectVars(n.b, out, depth + 1);
      return;
    case Op::And:
    case Op::Or:
    case Op::Call:
      list();
      return;
    case Op::Exist:
      out.push_back(n.a);
      collectVars(n.b, out, depth + 1);
      return;
    case Op::Forall:
      out.push_back(n.a);
      collectVars(n.b, out, depth + 1);
      collectVars(n.c, out, depth + 1);
      return;
  }
}

}  // namespace hatp::engine
