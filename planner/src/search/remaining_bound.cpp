#include "remaining_bound.hpp"

#include <algorithm>
#include <bit>
#include <cmath>

#include "hatp/eval.hpp"
#include "remaining_subtasks.hpp"

namespace hatp::engine {

namespace {

constexpr double kInf = RemainingBound::kInf;

// x * y for interval ends, where 0 * infinity is 0 (a factor that is exactly 0).
double times(double x, double y) {
  return x == 0 || y == 0 ? 0 : x * y;
}

}  // namespace

// Interval arithmetic over the expression with every variable, attribute and unknown
// function unbounded: numbers known only through constants, in-language functions (their
// bodies with unknown arguments), abs, min and max.
RemainingBound::Interval RemainingBound::interval(uint32_t e, int depth) const {
  const Interval any{-kInf, kInf};
  if (e == kNone || depth > 32) return any;
  const ExprNode& n = m_.exprs[e];
  switch (n.op) {
    case Op::Const: {
      if (n.imm == kNull) return any;
      double v = valueAsDouble(n.type.kind, n.imm);
      return {v, v};
    }
    case Op::SetSize:
      return {0, kInf};
    case Op::Eq:
    case Op::Ne:
    case Op::Lt:
    case Op::Le:
    case Op::Gt:
    case Op::Ge:
    case Op::And:
    case Op::Or:
    case Op::Not:
    case Op::Exist:
    case Op::Forall:
    case Op::SetHas:
      return {0, 1};
    case Op::Add: {
      Interval a = interval(n.a, depth + 1), b = interval(n.b, depth + 1);
      return {a.lo + b.lo, a.hi + b.hi};
    }
    case Op::Sub: {
      Interval a = interval(n.a, depth + 1), b = interval(n.b, depth + 1);
      return {a.lo - b.hi, a.hi - b.lo};
    }
    case Op::Neg: {
      Interval a = interval(n.a, depth + 1);
      return {-a.hi, -a.lo};
    }
    case Op::Mul: {
      Interval a = interval(n.a, depth + 1), b = interval(n.b, depth + 1);
      double p[4] = {times(a.lo, b.lo), times(a.lo, b.hi), times(a.hi, b.lo), times(a.hi, b.hi)};
      return {*std::min_element(p, p + 4), *std::max_element(p, p + 4)};
    }
    case Op::Call: {
      const FunctionInfo& fn = m_.functions[static_cast<uint32_t>(n.imm)];
      if (!fn.external) return fn.body == kNone ? any : interval(fn.body, depth + 1);
      auto arg = [&](uint32_t k) { return k < n.b ? interval(m_.lists[n.a + k], depth + 1) : any; };
      // The registry's built-ins (FunctionRegistry's constructor).
      if (fn.name == "abs" && n.b == 1) {
        Interval a = arg(0);
        double lo = a.lo >= 0 ? a.lo : a.hi <= 0 ? -a.hi : 0;
        return {lo, std::max(std::fabs(a.lo), std::fabs(a.hi))};
      }
      if ((fn.name == "min" || fn.name == "max") && n.b == 2) {
        Interval a = arg(0), b = arg(1);
        if (fn.name == "min") return {std::min(a.lo, b.lo), std::min(a.hi, b.hi)};
        return {std::max(a.lo, b.lo), std::max(a.hi, b.hi)};
      }
      return any;  // a C++ function (pathLength, a plugin's): nothing known
    }
    default:  // Var, AtomGet, Div, Mod
      return any;
  }
}

double RemainingBound::costLowerBound(uint32_t expr) const {
  if (expr == kNone) return 1;  // the default cost
  double lo = interval(expr, 0).lo;
  // Costs are checked non-negative when applied.
  return std::isnan(lo) || lo < 0 ? 0 : lo;
}

void RemainingBound::prepare(bool prune) {
  on_ = prune;
  if (ready_) return;
  ready_ = true;
  actionBound_.resize(m_.actions.size());
  for (size_t a = 0; a < m_.actions.size(); ++a)
    actionBound_[a] = costLowerBound(m_.actions[a].cost);
  bodyBegin_.resize(m_.methods.size());
  uint32_t bodies = 0;
  for (size_t k = 0; k < m_.methods.size(); ++k) {
    bodyBegin_[k] = bodies;
    bodies += static_cast<uint32_t>(m_.methods[k].decompositions.size());
  }
  bodyBound_.assign(bodies, kInf);
  // Least fixpoint from above (Bellman-Ford on the and-or graph): every value is the cost of
  // some derivation tree until it stops falling; with non-negative costs an optimal tree
  // needs no task twice on a path, so it settles within (compound tasks + 1) rounds.
  taskBound_.assign(m_.compoundTasks.size(), kInf);
  bool settled = false;
  for (size_t round = 0; round <= m_.compoundTasks.size() + 1 && !settled; ++round) {
    settled = true;
    for (size_t t = 0; t < m_.compoundTasks.size(); ++t) {
      double best = kInf;
      for (uint32_t methodId : m_.compoundTasks[t].methods) {
        const MethodSchema& ms = m_.methods[methodId];
        if (ms.goal != kNone) best = 0;  // the goal may hold when the task starts
        for (size_t di = 0; di < ms.decompositions.size(); ++di) {
          double sum = 0;
          for (const TaskRef& s : ms.decompositions[di].tasks) sum += task(s.primitive, s.id);
          bodyBound_[bodyBegin_[methodId] + di] = sum;
          best = std::min(best, sum);
        }
      }
      if (best < taskBound_[t]) {
        taskBound_[t] = best;
        settled = false;
      }
    }
  }
  if (!settled) {  // cannot happen (see above); 0 everywhere stays admissible
    std::fill(taskBound_.begin(), taskBound_.end(), 0.0);
    std::fill(bodyBound_.begin(), bodyBound_.end(), 0.0);
  }
  rootSuffix_.assign(goal_.size() + 1, 0.0);
  for (size_t k = goal_.size(); k-- > 0;)
    rootSuffix_[k] = rootSuffix_[k + 1] + task(goal_[k].primitive, goal_[k].id);
  memo_.reserve(256);
}

// The bodies from entry i on whose bound is not known yet, then outwards back to i.
double RemainingBound::networkFrom(uint32_t i) {
  chain_.clear();
  for (uint32_t j = i; j != kNone && memo_[j] < 0; j = agenda_[j].next) chain_.push_back(j);
  uint32_t after = agenda_[chain_.back()].next;
  double sum = after == kNone ? 0 : memo_[after];
  for (size_t k = chain_.size(); k-- > 0;) {
    const Agenda& a = agenda_[chain_[k]];
    if (!a.body) {
      sum += rootSuffix_[std::min<size_t>(a.done, goal_.size())];
    } else {
      forEachRemainingSubtask(*a.body, a.done, SubtaskOrder::Any, [&](uint32_t s) {
        const TaskRef& t = a.body->tasks[s];
        sum += task(t.primitive, t.id);
      });
    }
    memo_[chain_[k]] = sum;
  }
  return sum;
}

}  // namespace hatp::engine
