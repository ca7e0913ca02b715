// The HDDL translator's task networks, bindings, methods and problem (translator.hpp).
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include "hddl/syntax.hpp"
#include "hddl/translator.hpp"

namespace hatp::hddl {

// ---------------------------------------------------------------- task networks
bool Translator::taskNetwork(const SExprs& s, uint32_t subs, uint32_t ordering, bool ordered,
                             const Scope& scope, std::vector<ast::TaskCall>& out,
                             const std::string& where, SourceLoc whereLoc) {
  struct Sub {
    std::string label;
    uint32_t call;
  };
  std::vector<Sub> list;
  if (subs != kNone) {
    if (!s.isList(subs)) {
      sink_.error(s.loc(subs), "expected a list of subtasks");
      return true;
    }
    std::vector<uint32_t> items;
    if (ieq(s.head(subs), "and")) {
      for (uint32_t i = 1; i < s.size(subs); ++i) items.push_back(s.child(subs, i));
    } else if (s.size(subs) > 0) {
      items.push_back(subs);
    }
    for (uint32_t item : items) {
      if (!s.isList(item) || s.size(item) == 0 || s.isList(s.child(item, 0))) {
        sink_.error(s.loc(item),
                    "expected a subtask such as (task0 (drive ?v ?a ?b)) or (drive ?v ?a ?b)");
        continue;
      }
      if (s.size(item) == 2 && s.isList(s.child(item, 1)))
        list.push_back({std::string(s.atom(s.child(item, 0))), s.child(item, 1)});
      else
        list.push_back({"", item});
    }
  }
  std::unordered_map<std::string, size_t> labels;
  for (size_t i = 0; i < list.size(); ++i) {
    if (list[i].label.empty()) continue;
    if (!labels.emplace(list[i].label, i).second)
      sink_.error(s.loc(list[i].call),
                  "subtask label " + quoted(list[i].label) + " is used twice in " + where);
  }
  size_t count = list.size();
  std::vector<std::vector<size_t>> preds(count);
  if (ordered) {
    for (size_t i = 1; i < count; ++i) preds[i].push_back(i - 1);
    if (ordering != kNone && s.size(ordering) > 0)
      sink_.error(s.loc(ordering), "ordering constraints with ordered subtasks in " + where);
  } else if (ordering != kNone) {
    std::vector<uint32_t> items;
    if (!s.isList(ordering)) {
      sink_.error(s.loc(ordering), "expected ordering constraints such as (and (< task0 task1))");
    } else if (ieq(s.head(ordering), "and")) {
      for (uint32_t i = 1; i < s.size(ordering); ++i) items.push_back(s.child(ordering, i));
    } else if (s.size(ordering) > 0) {
      items.push_back(ordering);
    }
    for (uint32_t item : items) {
      if (s.size(item) != 3 || s.head(item) != "<" || s.isList(s.child(item, 1)) ||
          s.isList(s.child(item, 2))) {
        sink_.error(s.loc(item), "expected an ordering constraint (< label1 label2)");
        continue;
      }
      auto a = labels.find(std::string(s.atom(s.child(item, 1))));
      auto b = labels.find(std::string(s.atom(s.child(item, 2))));
      if (a == labels.end() || b == labels.end()) {
        uint32_t bad = a == labels.end() ? s.child(item, 1) : s.child(item, 2);
        sink_.error(s.loc(bad), "no subtask is labelled " + quoted(s.atom(bad)) + " in " + where);
        continue;
      }
      if (a->second == b->second) {
        sink_.error(s.loc(item), "subtask " + quoted(a->first) + " cannot come before itself");
        continue;
      }
      preds[b->second].push_back(a->second);
    }
  }
  // Topological order (Kahn, smallest index first); total when exactly one subtask is ready
  // at every step.
  std::vector<std::vector<size_t>> succs(count);
  std::vector<size_t> waiting(count, 0);
  for (size_t i = 0; i < count; ++i) {
    std::sort(preds[i].begin(), preds[i].end());
    preds[i].erase(std::unique(preds[i].begin(), preds[i].end()), preds[i].end());
    waiting[i] = preds[i].size();
    for (size_t j : preds[i]) succs[j].push_back(i);
  }
  std::set<size_t> ready;
  for (size_t i = 0; i < count; ++i)
    if (waiting[i] == 0) ready.insert(i);
  std::vector<size_t> order;
  bool total = true;
  std::string unordered;
  while (order.size() < count) {
    if (ready.empty()) {
      sink_.error(whereLoc, "the ordering constraints of " + where + " form a cycle");
      return true;
    }
    if (ready.size() > 1 && total) {
      total = false;
      auto name = [&](size_t i) {
        return list[i].label.empty() ? "#" + std::to_string(i + 1) : list[i].label;
      };
      unordered = quoted(name(*ready.begin())) + " and " + quoted(name(*std::next(ready.begin())));
    }
    size_t next = *ready.begin();
    ready.erase(ready.begin());
    order.push_back(next);
    for (size_t j : succs[next])
      if (--waiting[j] == 0) ready.insert(j);
  }
  if (!total && !opt_.allowPartialOrder) {
    sink_.error(whereLoc, "partial order is not supported (total-order fragment): subtasks " +
                              unordered + " of " + where + " are not ordered");
    return true;
  }
  auto label = [&](size_t i) {
    return list[i].label.empty() ? "__" + std::to_string(i) : list[i].label;
  };
  std::vector<size_t> emit = order;
  if (!total) {
    emit.clear();
    for (size_t i = 0; i < count; ++i) emit.push_back(i);
  }
  for (size_t k = 0; k < emit.size(); ++k) {
    size_t i = emit[k];
    uint32_t call = list[i].call;
    ast::TaskCall tc;
    tc.loc = s.loc(call);
    tc.label = label(i);
    tc.name = std::string(s.head(call));
    if (total) {
      if (k > 0) tc.after.push_back({label(emit[k - 1]), tc.loc});
    } else {
      for (size_t j : preds[i]) tc.after.push_back({label(j), tc.loc});
    }
    const Signature* sig = nullptr;
    if (auto it = decl_.tasks.find(tc.name); it != decl_.tasks.end())
      sig = &it->second;
    else if (auto at = decl_.actionSigs.find(tc.name); at != decl_.actionSigs.end())
      sig = &at->second;
    if (!sig) {
      sink_.error(tc.loc, "unknown task or action " + quoted(tc.name));
      continue;
    }
    if (sig->params.size() != s.size(call) - 1) {
      sink_.error(tc.loc, quoted(tc.name) + " takes " + std::to_string(sig->params.size()) +
                              " arguments, " + std::to_string(s.size(call) - 1) + " given");
      continue;
    }
    for (uint32_t a = 1; a < s.size(call); ++a) {
      uint32_t arg = s.child(call, a);
      tc.args.push_back(term(s, arg, scope));
      const auto& param = sig->params[a - 1];
      checkArgType(s, arg, scope, param.type.empty() ? "object" : param.type, quoted(tc.name));
    }
    out.push_back(std::move(tc));
  }
  return total;
}

// ---------------------------------------------------------------- conditions and bindings
ast::ExprPtr Translator::translate(const Cond& c, Scope& scope) {
  rename_ = c.rename.get();
  ast::ExprPtr e = formula(*c.s, c.node, scope, 1);
  rename_ = nullptr;
  return e;
}

ast::ExprPtr Translator::translateInverse(const Cond& c, Scope& scope) {
  const SExprs& s = *c.s;
  uint32_t n = c.node;
  rename_ = c.rename.get();
  SourceLoc loc = s.loc(n);
  const PredRec* p = predicate(s, n);
  ast::ExprPtr e = boolExpr(false, loc);
  if (p) {
    checkAtomArgs(s, n, *p, scope);
    index_.use(p->name);
    e = binaryExpr(">>", term(s, s.child(n, 1), scope),
                   attrExpr(term(s, s.child(n, 2), scope), ReverseIndex::attribute(p->name), loc),
                   loc);
  }
  rename_ = nullptr;
  return e;
}

void Translator::bindings(const std::vector<Cond>& conds, const std::vector<Var>& declared,
                          const std::set<std::string>& used, Scope& scope, ast::Block& pre,
                          std::vector<ast::Binding>& out, SourceLoc loc) {
  std::vector<Var> vars = opt_.orderBindings ? order_.order(conds, declared, scope) : declared;
  std::vector<std::vector<const Cond*>> at(vars.size() + 1);
  for (const Cond& c : conds) {
    size_t pos = 0;
    for (const auto& v : c.vars)
      for (size_t i = 0; i < vars.size(); ++i)
        if (vars[i].name == v) pos = std::max(pos, i + 1);
    at[pos].push_back(&c);
  }
  for (const Cond* c : at[0]) pre.push_back(translate(*c, scope));
  for (size_t i = 0; i < vars.size(); ++i) {
    ast::Binding b;
    b.loc = loc;
    b.var = vars[i].name;
    b.typeName = typeRef(vars[i].type, loc);
    scope.push_back(vars[i]);
    const Cond* inverse = opt_.reverseIndex ? index_.generator(at[i + 1], vars[i].name) : nullptr;
    for (const Cond* c : at[i + 1])
      b.condition.push_back(c == inverse ? translateInverse(*c, scope) : translate(*c, scope));
    // A parameter nothing mentions only needs to exist: its first candidate will do.
    b.kind = used.count(b.var) || !b.condition.empty() ? ast::Binding::Kind::Select
                                                       : ast::Binding::Kind::SelectOnce;
    out.push_back(std::move(b));
  }
}

void Translator::subtaskVars(const SExprs& s, uint32_t subs, std::set<std::string>& out) const {
  if (subs == kNone) return;
  for (const auto& v : freeVars(s, subs)) out.insert(v);
}

// ---------------------------------------------------------------- methods
void Translator::method(const SExprs& s, uint32_t n) {
  std::string methodName;
  if (!nameOf(s, n, "method", methodName)) return;
  SourceLoc loc = s.loc(n);
  if (auto [first, fresh] = methodNames_.emplace(methodName, loc); !fresh) {
    sink_.error(loc, "method " + quoted(methodName) + " is declared twice (first at line " +
                         std::to_string(first->second.line) + ")");
    return;
  }
  std::vector<TypedName> params;
  uint32_t head = kNone, subs = kNone, ordering = kNone;
  bool ordered = false;
  std::vector<uint32_t> conds;
  std::vector<uint32_t> condSources;
  for (const auto& [key, value] : fields(s, n, 2, "method")) {
    if (key == ":parameters")
      params = typedList(s, value, 0, true);
    else if (key == ":task")
      head = value;
    else if (key == ":precondition" || key == ":constraints")
      condSources.push_back(value);
    else if (key == ":ordered-subtasks" || key == ":ordered-tasks")
      subs = value, ordered = true;
    else if (key == ":subtasks" || key == ":tasks")
      subs = value;
    else if (key == ":ordering" || key == ":order")
      ordering = value;
    else
      sink_.error(s.loc(value), "unknown or unsupported method field " + quoted(key));
  }
  for (uint32_t c : condSources) conjuncts(s, c, conds);
  if (head == kNone || s.head(head).empty()) {
    sink_.error(loc, "method " + quoted(methodName) + " needs a :task such as (deliver ?p ?l)");
    return;
  }
  std::string taskName(s.head(head));
  auto ti = decl_.tasks.find(taskName);
  if (ti == decl_.tasks.end()) {
    sink_.error(s.loc(head),
                decl_.actionSigs.count(taskName)
                    ? quoted(taskName) + " is an action: a method decomposes an abstract task"
                    : "unknown task " + quoted(taskName) + " (declare it with (:task ...))");
    return;
  }
  const Signature& task = ti->second;
  if (task.params.size() != s.size(head) - 1) {
    sink_.error(s.loc(head), "task " + quoted(taskName) + " takes " +
                                 std::to_string(task.params.size()) + " arguments, " +
                                 std::to_string(s.size(head) - 1) + " given");
    return;
  }
  Scope all = scopeOf(params);
  ast::MethodDecl md;
  md.name = taskName;
  md.loc = loc;
  ast::Decomposition dd;
  dd.name = methodName;
  dd.loc = loc;
  Scope scope;
  std::set<std::string> headVars;
  std::vector<ast::ExprPtr> headChecks;
  for (uint32_t i = 1; i < s.size(head); ++i) {
    uint32_t arg = s.child(head, i);
    std::string taskType = task.params[i - 1].type.empty() ? "object" : task.params[i - 1].type;
    std::string_view a = s.atom(arg);
    const Var* v = isVariable(a) ? findVar(all, a) : nullptr;
    if (v && !headVars.count(v->name)) {
      headVars.insert(v->name);
      md.params.push_back({s.loc(arg), typeRef(v->type, s.loc(arg)), v->name});
      scope.push_back(*v);
      continue;
    }
    if (isVariable(a) && !v) {
      sink_.error(s.loc(arg),
                  "variable " + quoted(a) + " of the task is not among the method's :parameters");
      continue;
    }
    // A constant or a repeated variable: a fresh parameter equal to it.
    std::string fresh = "?__arg" + std::to_string(i);
    md.params.push_back({s.loc(arg), typeRef(taskType, s.loc(arg)), fresh});
    headChecks.push_back(
        binaryExpr("==", nameExpr(fresh, s.loc(arg)), term(s, arg, all), s.loc(arg)));
    scope.push_back({fresh, taskType});
  }
  for (auto& c : headChecks) dd.preconditions.push_back(std::move(c));
  std::vector<Var> extra;
  for (const auto& v : all)
    if (!headVars.count(v.name)) extra.push_back(v);
  std::set<std::string> used;
  subtaskVars(s, subs, used);
  for (uint32_t c : conds)
    for (const auto& v : freeVars(s, c)) {
      if (!findVar(all, v))
        sink_.error(s.loc(c), "unknown variable " + quoted(v) + " in method " + quoted(methodName));
      used.insert(v);
    }
  Scope body = scope;
  body.insert(body.end(), extra.begin(), extra.end());
  bool total =
      taskNetwork(s, subs, ordering, ordered, body, dd.tasks, "method " + quoted(methodName), loc);
  PendingMethod pm;
  for (uint32_t c : conds) pm.own.push_back(ownCondition(s, c));
  for (uint32_t i = 1; i < s.size(head); ++i) {
    std::string_view a = s.atom(s.child(head, i));
    bool first =
        isVariable(a) && std::find(pm.headVars.begin(), pm.headVars.end(), a) == pm.headVars.end();
    pm.headVars.push_back(first ? std::string(a) : std::string());
  }
  pm.md = std::move(md);
  pm.dd = std::move(dd);
  pm.task = taskName;
  pm.extra = std::move(extra);
  pm.used = std::move(used);
  pm.scope = std::move(scope);
  pm.body = std::move(body);
  pm.loc = loc;
  pm.total = total;
  pending_.push_back(std::move(pm));
}

void Translator::finishMethods() {
  if (opt_.pullup) pullup_.prepare(pending_);
  for (auto& pm : pending_) {
    std::vector<Cond> conds =
        opt_.pullup && pm.total ? pullup_.conditions(pm.dd.tasks, pm.own, pm.body) : pm.own;
    bindings(conds, pm.extra, pm.used, pm.scope, pm.dd.preconditions, pm.dd.bindings, pm.loc);
    pm.md.decompositions.push_back(std::move(pm.dd));
    methodTasks_.insert(pm.task);
    out_.program.methods.push_back(std::move(pm.md));
  }
  pending_.clear();
}

ast::MethodDecl Translator::placeholder(const Signature& sig) {
  ast::MethodDecl md;
  md.name = sig.name;
  md.loc = sig.loc;
  for (const auto& p : sig.params)
    md.params.push_back({p.loc, typeRef(p.type.empty() ? "object" : p.type, p.loc), p.name});
  ast::Decomposition dd;
  dd.name = "__no_method";
  dd.loc = sig.loc;
  dd.preconditions.push_back(boolExpr(false, sig.loc));
  md.decompositions.push_back(std::move(dd));
  return md;
}

void Translator::placeholderMethods() {
  std::set<std::string> narrowed;
  for (const auto& md : out_.program.methods) {
    const Signature& sig = decl_.tasks[md.name];
    for (size_t i = 0; i < md.params.size() && i < sig.params.size(); ++i) {
      std::string taskType = sig.params[i].type.empty() ? "object" : sig.params[i].type;
      if (!decl_.isSubtype(taskType, hddlType(md.params[i].typeName))) narrowed.insert(md.name);
    }
  }
  std::vector<ast::MethodDecl> methods;
  std::set<std::string> placed;
  for (auto& md : out_.program.methods) {
    if (narrowed.count(md.name) && placed.insert(md.name).second)
      methods.push_back(placeholder(decl_.tasks[md.name]));
    methods.push_back(std::move(md));
  }
  for (const auto& name : decl_.taskOrder)
    if (!methodTasks_.count(name)) methods.push_back(placeholder(decl_.tasks[name]));
  out_.program.methods = std::move(methods);
}

std::string Translator::hddlType(const std::string& internal) const {
  for (const auto& t : decl_.types)
    if (t.internal == internal) return t.name;
  return internal;
}

// ---------------------------------------------------------------- problem
void Translator::htn(const SExprs& s, uint32_t n) {
  std::vector<TypedName> params;
  uint32_t subs = kNone, ordering = kNone;
  bool ordered = false;
  std::vector<uint32_t> conds;
  for (const auto& [key, value] : fields(s, n, 1, ":htn")) {
    if (key == ":parameters")
      params = typedList(s, value, 0, true);
    else if (key == ":ordered-subtasks" || key == ":ordered-tasks")
      subs = value, ordered = true;
    else if (key == ":subtasks" || key == ":tasks")
      subs = value;
    else if (key == ":ordering" || key == ":order")
      ordering = value;
    else if (key == ":constraints")
      conjuncts(s, value, conds);
    else
      sink_.error(s.loc(value), "unknown or unsupported :htn field " + quoted(key));
  }
  Scope all = scopeOf(params);
  SourceLoc loc = s.loc(n);
  if (params.empty() && conds.empty()) {
    std::vector<ast::TaskCall> calls;
    Scope none;
    if (taskNetwork(s, subs, ordering, ordered, none, calls, "the initial task network", loc)) {
      for (const auto& c : calls) {
        HddlGoalTask g;
        g.name = c.name;
        g.loc = c.loc;
        for (const auto& a : c.args) g.args.push_back(a->text);
        out_.goal.push_back(std::move(g));
      }
      return;
    }
  }
  // Parameters, constraints or a partial order: a hidden task whose one method is the network.
  ast::MethodDecl md;
  md.name = kTopTask;
  md.loc = loc;
  ast::Decomposition dd;
  dd.name = kTopTask;
  dd.loc = loc;
  std::set<std::string> used;
  subtaskVars(s, subs, used);
  for (uint32_t c : conds)
    for (const auto& v : freeVars(s, c)) used.insert(v);
  bool total =
      taskNetwork(s, subs, ordering, ordered, all, dd.tasks, "the initial task network", loc);
  std::vector<Cond> condList;
  for (uint32_t c : conds) condList.push_back(ownCondition(s, c));
  if (opt_.pullup && total) condList = pullup_.conditions(dd.tasks, condList, all);
  Scope scope;
  bindings(condList, all, used, scope, dd.preconditions, dd.bindings, loc);
  md.decompositions.push_back(std::move(dd));
  out_.program.methods.push_back(std::move(md));
  out_.goal.push_back({kTopTask, {}, loc});
}

int64_t Translator::entityId(std::string_view name) const {
  auto it = decl_.entityIndex.find(name);
  return it == decl_.entityIndex.end() ? -1 : static_cast<int64_t>(it->second);
}

void Translator::init(const SExprs& s, uint32_t n) {
  const double radix = static_cast<double>(decl_.entities.size());
  for (uint32_t i = 1; i < s.size(n); ++i) {
    uint32_t f = s.child(n, i);
    SourceLoc loc = s.loc(f);
    std::string_view h = s.head(f);
    if (h.empty()) {
      sink_.error(loc, "expected a ground atom such as (at truck1 depot)");
      continue;
    }
    if (ieq(h, "not")) {
      sink_.error(loc,
                  "negative literals in :init are not needed (everything not listed is false)");
      continue;
    }
    if (h == "=") {
      // (= (total-cost) 0): the initial cost.
      if (totalCost_ && s.size(f) == 3 && s.isList(s.child(f, 1)) && s.size(s.child(f, 1)) == 1 &&
          s.head(s.child(f, 1)) == "total-cost" && !s.isList(s.child(f, 2)) &&
          s.atom(s.child(f, 2)) == "0")
        continue;
      sink_.error(loc, "numeric fluents in :init are not supported");
      continue;
    }
    const PredRec* p = predicate(s, f);
    if (!p) continue;
    std::vector<int64_t> ids;
    bool ok = true;
    for (uint32_t a = 1; a < s.size(f); ++a) {
      uint32_t arg = s.child(f, a);
      std::string_view name = s.atom(arg);
      int64_t id = s.isList(arg) || isVariable(name) ? -1 : entityId(name);
      if (id < 0) {
        sink_.error(s.loc(arg), s.isList(arg) || isVariable(name)
                                    ? std::string("expected an object name")
                                    : "unknown object " + quoted(name));
        ok = false;
        continue;
      }
      if (!decl_.isSubtype(decl_.entities[id].type, p->argTypes[a - 1])) {
        sink_.error(s.loc(arg), quoted(name) + " has type " + quoted(decl_.entities[id].type) +
                                    ", predicate " + quoted(p->name) + " expects " +
                                    quoted(p->argTypes[a - 1]));
        ok = false;
      }
      ids.push_back(id);
    }
    if (!ok) continue;
    ast::FactAssign fact;
    fact.loc = loc;
    fact.attr = p->name;
    size_t k = ids.size();
    fact.entity = k == 0 ? kWorld : decl_.entities[ids[0]].name;
    if (k <= 1) {
      fact.value = boolExpr(true, loc);
    } else if (k == 2) {
      fact.add = true;
      fact.value = nameExpr(decl_.entities[ids[1]].name, loc);
    } else {
      fact.add = true;
      double packed = 0;
      for (size_t a = 1; a < k; ++a) packed = packed * radix + static_cast<double>(ids[a]);
      fact.value = intExpr(static_cast<int64_t>(packed), loc);
    }
    out_.program.facts.push_back(std::move(fact));
  }
}

void Translator::stateGoal(const SExprs& s, uint32_t n) {
  if (s.size(n) != 2) {
    sink_.error(s.loc(n), "expected (:goal FORMULA)");
    return;
  }
  ast::ActionDecl a;
  a.name = kGoalAction;
  a.loc = s.loc(n);
  Scope scope;
  std::vector<uint32_t> cs;
  conjuncts(s, s.child(n, 1), cs);
  for (uint32_t c : cs) a.preconditions.push_back(formula(s, c, scope, 1));
  out_.program.actions.push_back(std::move(a));
  out_.goal.push_back({kGoalAction, {}, s.loc(n)});
}

}  // namespace hatp::hddl
