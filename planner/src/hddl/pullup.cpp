// The pullup pass (pullup.hpp).
#include "hddl/pullup.hpp"

#include <algorithm>
#include <map>
#include <memory>
#include <set>

namespace hatp::hddl {

void Pullup::prepare(const std::vector<PendingMethod>& methods) {
  computeTaskWrites(methods);
  computeEntryConditions(methods);
  for (const auto& [task, conds] : entryConditions_)
    stats_.entryConditions += static_cast<uint32_t>(conds.size());
}

std::vector<Cond> Pullup::conditions(const std::vector<ast::TaskCall>& calls,
                                     const std::vector<Cond>& own, const Scope& scope) {
  std::vector<Cond> conds = pulledConditions(calls, own, scope);
  if (conds.size() > own.size()) {
    ++stats_.methods;
    stats_.literals += static_cast<uint32_t>(conds.size() - own.size());
  }
  return conds;
}

// A literal that can be pulled up: a predicate atom or an equality of terms, or its negation.
// `pred` is the predicate's name, "=" for an equality.
bool Pullup::simpleLiteral(const SExprs& s, uint32_t n, std::string& pred) const {
  if (ieq(s.head(n), "not") && s.size(n) == 2) n = s.child(n, 1);
  std::string_view h = s.head(n);
  if (h.empty()) return false;
  if (h != "=" && !d_.predIndex.count(h)) return false;
  if (h == "=" && s.size(n) != 3) return false;
  for (uint32_t i = 1; i < s.size(n); ++i)
    if (s.isList(s.child(n, i))) return false;
  pred = std::string(h);
  return true;
}

// Pullup (HddlOptions::pullup): the literals a totally ordered body's subtasks need when they
// start that hold when the method is tried exactly when they hold when the subtask starts,
// added to the method's own conditions `own`, renamed to the subtask's arguments. A subtask
// needs its action's precondition literals, or its compound task's entry conditions. A
// literal qualifies when it is static or an equality, or when no earlier subtask may write it
// (typed: `literalTypes` against the earlier subtasks' WritePatterns). The subtask still
// checks them; what changes is that the method's free variables are bound against the state
// (and a failing method is cut) before anything is decomposed.
std::vector<Cond> Pullup::pulledConditions(const std::vector<ast::TaskCall>& calls,
                                           const std::vector<Cond>& own, const Scope& scope) const {
  std::vector<Cond> conds = own;
  std::set<std::string> seen;
  for (const Cond& c : conds) {
    std::string text;
    condText(c, c.node, text);
    seen.insert(std::move(text));
  }
  std::vector<WritePattern> writtenBefore;
  bool unknownBefore = false;
  for (const auto& call : calls) {
    for (Cond& cond : subtaskNeeds(call)) {
      std::string pred;
      if (!simpleLiteral(*cond.s, cond.node, pred)) continue;
      std::vector<std::string> types = literalTypes(cond, scope);
      const PredRec* p = pred == "=" ? nullptr : &d_.preds[d_.predIndex.find(pred)->second];
      // An entry condition of a method that narrows a parameter's type may name a predicate
      // the caller's wider variable does not have.
      if (p && !fitsPredicate(types, *p)) continue;
      // Terms of unrelated types are never equal: such an equality says nothing worth a test.
      if (!p && types.size() == 2 && !d_.typesOverlap(types[0], types[1])) continue;
      bool fixed = !p || !p->written;
      if (!fixed && (unknownBefore || mayWrite(writtenBefore, pred, types))) continue;
      for (const auto& v : freeVars(*cond.s, cond.node)) {
        std::string_view r = renamedBy(cond, v);
        if (isVariable(r)) cond.vars.insert(std::string(r));
      }
      std::string text;
      condText(cond, cond.node, text);
      if (seen.insert(std::move(text)).second) conds.push_back(std::move(cond));
    }
    if (const std::vector<WritePattern>* w = writesOf(call.name))
      writtenBefore.insert(writtenBefore.end(), w->begin(), w->end());
    else
      unknownBefore = true;
  }
  return conds;
}

// The literals a subtask needs when it starts, with its parameters renamed to the call's
// arguments: an action's precondition literals, a compound task's entry conditions.
std::vector<Cond> Pullup::subtaskNeeds(const ast::TaskCall& call) const {
  std::vector<Cond> out;
  auto a = d_.actionInfo.find(call.name);
  if (a != d_.actionInfo.end()) {
    const ActionInfo& info = a->second;
    if (info.precondition == kNone || info.params.size() != call.args.size()) return out;
    auto rename = std::make_shared<std::unordered_map<std::string, std::string>>();
    for (size_t i = 0; i < info.params.size(); ++i) (*rename)[info.params[i]] = call.args[i]->text;
    std::vector<uint32_t> cs;
    conjuncts(*d_.domain, info.precondition, cs);
    std::string pred;
    for (uint32_t c : cs)
      if (simpleLiteral(*d_.domain, c, pred)) out.push_back({d_.domain, c, rename, {}});
    return out;
  }
  auto e = entryConditions_.find(call.name);
  if (e == entryConditions_.end()) return out;
  for (const Cond& c : e->second) {
    auto rename = std::make_shared<std::unordered_map<std::string, std::string>>();
    bool ok = true;
    for (const auto& [from, to] : *c.rename) {
      size_t i = taskParamIndex(to);
      if (i == kNoParam)
        (*rename)[from] = to;
      else if (i < call.args.size())
        (*rename)[from] = call.args[i]->text;
      else
        ok = false;
    }
    if (ok) out.push_back({c.s, c.node, rename, {}});
  }
  return out;
}

size_t Pullup::taskParamIndex(std::string_view name) {
  if (name.substr(0, 4) != "?__p" || name.size() == 4) return kNoParam;
  size_t i = 0;
  for (char ch : name.substr(4)) {
    if (ch < '0' || ch > '9') return kNoParam;
    i = i * 10 + static_cast<size_t>(ch - '0');
  }
  return i;
}

// What a subtask may write; null when it is neither an action nor a task (an error).
const std::vector<WritePattern>* Pullup::writesOf(const std::string& name) const {
  static const std::vector<WritePattern> kNothing;
  if (auto a = d_.actionInfo.find(name); a != d_.actionInfo.end()) return &a->second.writes;
  if (!d_.tasks.count(name)) return nullptr;
  auto w = taskWrites_.find(name);
  return w == taskWrites_.end() ? &kNothing : &w->second;
}

// The static types of a literal's arguments in `scope`, after its renaming ("" unknown).
std::vector<std::string> Pullup::literalTypes(const Cond& c, const Scope& scope) const {
  const SExprs& s = *c.s;
  uint32_t n = c.node;
  if (ieq(s.head(n), "not") && s.size(n) == 2) n = s.child(n, 1);
  std::vector<std::string> types;
  for (uint32_t i = 1; i < s.size(n); ++i) {
    std::string_view a = renamedBy(c, s.atom(s.child(n, i)));
    if (isVariable(a)) {
      const Var* v = findVar(scope, a);
      types.push_back(v ? v->type : "");
    } else {
      auto it = d_.entityIndex.find(a);
      types.push_back(it == d_.entityIndex.end() ? "" : d_.entities[it->second].type);
    }
  }
  return types;
}

bool Pullup::fitsPredicate(const std::vector<std::string>& types, const PredRec& p) const {
  if (types.size() != p.argTypes.size()) return false;
  for (size_t i = 0; i < types.size(); ++i)
    if (types[i].empty() || !d_.isSubtype(types[i], p.argTypes[i])) return false;
  return true;
}

bool Pullup::mayWrite(const std::vector<WritePattern>& written, const std::string& pred,
                      const std::vector<std::string>& types) const {
  for (const auto& w : written) {
    if (w.pred != pred) continue;
    if (w.types.size() != types.size()) return true;
    bool overlap = true;
    for (size_t i = 0; overlap && i < types.size(); ++i)
      overlap = d_.typesOverlap(w.types[i], types[i]);
    if (overlap) return true;
  }
  return false;
}

// What each compound task's decompositions may write: its methods' subtasks' writes, to a
// fixpoint (tasks call each other recursively).
void Pullup::computeTaskWrites(const std::vector<PendingMethod>& methods) {
  std::unordered_map<std::string, std::set<std::string>> keys;
  for (bool changed = true; changed;) {
    changed = false;
    for (const auto& pm : methods)
      for (const auto& call : pm.dd.tasks) {
        const std::vector<WritePattern>* w = writesOf(call.name);
        if (!w) continue;
        std::vector<WritePattern> copy = *w;  // may be this task's own list
        for (auto& p : copy)
          if (keys[pm.task].insert(p.key()).second) {
            taskWrites_[pm.task].push_back(std::move(p));
            changed = true;
          }
      }
  }
}

// A method condition as an entry condition of its task: a simple literal whose variables are
// all the task's parameters, renamed to `?__pI`; nothing when it names another variable.
std::optional<Cond> Pullup::asEntryCondition(const Cond& c,
                                             const std::vector<std::string>& headVars) const {
  std::string pred;
  if (!simpleLiteral(*c.s, c.node, pred)) return std::nullopt;
  auto rename = std::make_shared<std::unordered_map<std::string, std::string>>();
  for (const auto& v : freeVars(*c.s, c.node)) {
    std::string_view r = renamedBy(c, v);
    if (!isVariable(r)) {
      (*rename)[v] = std::string(r);
      continue;
    }
    auto it = std::find(headVars.begin(), headVars.end(), r);
    if (it == headVars.end()) return std::nullopt;
    (*rename)[v] = taskParamName(static_cast<size_t>(it - headVars.begin()));
  }
  return Cond{c.s, c.node, rename, {}};
}

// Entry conditions: the literals over a task's parameters that every method of the task
// requires when it is tried (its own conditions and what the pullup adds), so that they hold
// whenever the task is decomposed at all. A least fixpoint from none, rounds capped: every
// round's sets are sound, a later round only adds literals.
void Pullup::computeEntryConditions(const std::vector<PendingMethod>& methods) {
  std::map<std::string, std::vector<size_t>> methodsOf;
  for (size_t i = 0; i < methods.size(); ++i) methodsOf[methods[i].task].push_back(i);
  for (int round = 0; round < 32; ++round) {
    ++stats_.rounds;
    bool changed = false;
    for (const auto& [task, ms] : methodsOf) {
      std::vector<Cond> common;
      std::vector<std::string> commonKeys;
      for (size_t k = 0; k < ms.size(); ++k) {
        const PendingMethod& pm = methods[ms[k]];
        std::vector<Cond> conds =
            pm.total ? pulledConditions(pm.dd.tasks, pm.own, pm.body) : pm.own;
        std::vector<Cond> entry;
        std::vector<std::string> keys;
        for (const Cond& c : conds) {
          std::optional<Cond> e = asEntryCondition(c, pm.headVars);
          if (!e) continue;
          std::string text;
          condText(*e, e->node, text);
          bool keep =
              k == 0 || std::find(commonKeys.begin(), commonKeys.end(), text) != commonKeys.end();
          if (keep && std::find(keys.begin(), keys.end(), text) == keys.end()) {
            keys.push_back(std::move(text));
            entry.push_back(std::move(*e));
          }
        }
        common = std::move(entry);
        commonKeys = std::move(keys);
        if (common.empty()) break;
      }
      std::vector<Cond>& old = entryConditions_[task];
      if (old.size() != common.size()) {
        old = std::move(common);
        changed = true;
      }
    }
    if (!changed) break;
  }
}

}  // namespace hatp::hddl
