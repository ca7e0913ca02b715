#include "failure_explainer.hpp"

#include <algorithm>
#include <cstdio>
#include <string_view>

namespace hatp::engine {

namespace {

constexpr size_t kMaxEnclosing = 8;  // enclosing tasks kept per record
constexpr size_t kMaxConditionText = 200;

bool before(SourceLoc a, SourceLoc b) {
  return a.line < b.line || (a.line == b.line && a.column < b.column);
}

// Where an expression starts in its file: its leftmost position (a binary node is placed at
// its operator).
SourceLoc startOf(const Model& m, uint32_t expr) {
  const ExprNode& n = m.exprs[expr];
  SourceLoc best = n.loc;
  auto consider = [&](uint32_t child) {
    if (child >= m.exprs.size()) return;
    SourceLoc c = startOf(m, child);
    if (c.line && c.file == n.loc.file && (best.line == 0 || before(c, best))) best = c;
  };
  forEachChild(m, expr, consider);
  return best;
}

// Byte offset of (line, column) in `text`; columns count UTF-8 code points.
size_t offsetOf(std::string_view text, SourceLoc loc) {
  size_t i = 0;
  for (uint32_t line = 1; line < loc.line && i < text.size(); ++i)
    if (text[i] == '\n') ++line;
  for (uint32_t col = 1; col < loc.column && i < text.size() && text[i] != '\n'; ++col) {
    ++i;
    while (i < text.size() && (static_cast<unsigned char>(text[i]) & 0xC0) == 0x80) ++i;
  }
  return i;
}

// The condition (or binding) written at `loc`, as one line: up to the `;` that ends it in
// HATP, or the closing parenthesis of an HDDL form; comments dropped, spaces collapsed.
std::string writtenAt(const Model& m, SourceLoc loc) {
  if (loc.line == 0 || loc.file >= m.sources.texts.size()) return "";
  std::string_view text = m.sources.texts[loc.file];
  size_t i = offsetOf(text, loc);
  bool form = i < text.size() && text[i] == '(';
  std::string out;
  int depth = 0;
  bool inString = false;
  for (; i < text.size() && out.size() < kMaxConditionText; ++i) {
    char c = text[i];
    if (inString) {
      out += c;
      if (c == '"') inString = false;
      continue;
    }
    if ((c == '/' && i + 1 < text.size() && text[i + 1] == '/') || (form && c == ';')) {
      while (i < text.size() && text[i] != '\n') ++i;
      c = ' ';
    } else if (c == ';' && depth == 0) {
      break;
    } else if (c == '(' || c == '{' || c == '[') {
      ++depth;
    } else if (c == ')' || c == '}' || c == ']') {
      if (depth == 0) break;
      if (--depth == 0 && form) {
        out += c;
        break;
      }
    } else if (c == '"') {
      inString = true;
    }
    bool space = c == ' ' || c == '\t' || c == '\n' || c == '\r';
    if (space) {
      if (!out.empty() && out.back() != ' ') out += ' ';
    } else {
      out += c;
    }
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  if (out.size() >= kMaxConditionText) out += "…";
  return out;
}

std::string locationText(const Model& m, SourceLoc loc) {
  if (loc.line == 0) return "";
  std::string s = loc.file < m.sources.names.size() ? m.sources.names[loc.file] : "<input>";
  return s + ":" + std::to_string(loc.line) + ":" + std::to_string(loc.column);
}

}  // namespace

void FailureExplainer::begin(Kind kind, size_t steps) {
  ++stats_.records;
  have_ = true;
  kind_ = kind;
  steps_ = static_cast<uint32_t>(steps);
  treeNodes_ = static_cast<uint32_t>(tree_.size());
  deeper_ = depthKeyOf(steps, tree_.size()) + 1;
  method_ = binding_ = action_ = condition_ = kNone;
  decomposition_ = -1;
  block_ = {};
  rule_ = nullptr;
  alsoFailed_.clear();
  frame_.clear();
  within_.clear();
  taskArgs_.clear();
}

void FailureExplainer::copyEnclosing(uint32_t tree) {
  for (; tree != kNone && within_.size() < kMaxEnclosing; tree = tree_[tree].parent) {
    const TreeRec& r = tree_[tree];
    if (r.primitive) continue;
    within_.push_back(
        {r.task, r.method, static_cast<uint32_t>(taskArgs_.size()), r.argc, r.decomposition});
    taskArgs_.insert(taskArgs_.end(), values_.begin() + r.args, values_.begin() + r.args + r.argc);
  }
}

void FailureExplainer::copyAction(uint32_t action, const Value* args, uint32_t parentTree) {
  action_ = action;
  frame_.assign(args, args + m_.actions[action].params.size());
  copyEnclosing(parentTree);
}

uint32_t FailureExplainer::failingConjunct(uint32_t expr, Value* frame, Evaluator& eval) const {
  while (expr != kNone && m_.exprs[expr].op == Op::And) {
    const ExprNode& n = m_.exprs[expr];
    uint32_t failing = kNone;
    for (uint32_t i = 0; i < n.b && failing == kNone; ++i)
      if (!eval.test(m_.lists[n.a + i], frame)) failing = m_.lists[n.a + i];
    if (failing == kNone) break;
    expr = failing;
  }
  return expr;
}

void FailureExplainer::methodPrecondition(uint32_t task, uint32_t args, uint32_t argc,
                                          uint32_t method, int32_t decomposition, Value* frame,
                                          uint32_t parentTree, Evaluator& eval, size_t steps) {
  if (deeper(depthKeyOf(steps, tree_.size()))) {
    begin(Kind::MethodPrecondition, steps);
  } else {
    // As deep as the deepest: another decomposition of the same task (same arguments).
    if (kind_ != Kind::MethodPrecondition || within_.empty() || within_[0].task != task ||
        within_[0].argc != argc || alsoFailed_.size() >= kMaxAlsoFailed ||
        !std::equal(taskArgs_.begin(), taskArgs_.begin() + argc, values_.begin() + args))
      return;
    for (const OtherDecomposition& o : alsoFailed_)
      if (o.method == method && o.decomposition == decomposition) return;
    if (method == method_ && decomposition == decomposition_) return;
    uint32_t expr = m_.methods[method].decompositions[decomposition].precondition;
    alsoFailed_.push_back({method, decomposition, failingConjunct(expr, frame, eval)});
    return;
  }
  method_ = method;
  decomposition_ = decomposition;
  const MethodSchema& ms = m_.methods[method];
  frame_.assign(frame, frame + std::max<size_t>(ms.frameSize, argc));
  condition_ = failingConjunct(ms.decompositions[decomposition].precondition, frame, eval);
  within_.push_back({task, method, 0, argc, decomposition});
  taskArgs_.insert(taskArgs_.end(), values_.begin() + args, values_.begin() + args + argc);
  copyEnclosing(parentTree);
}

void FailureExplainer::binding(uint32_t method, int32_t decomposition, uint32_t binding,
                               const Value* frame, uint32_t tree, size_t steps) {
  begin(Kind::Binding, steps);
  method_ = method;
  decomposition_ = decomposition;
  binding_ = binding;
  frame_.assign(frame, frame + m_.methods[method].frameSize);
  copyEnclosing(tree);
}

void FailureExplainer::actionPrecondition(uint32_t action, Value* frame, uint32_t parentTree,
                                          Evaluator& eval, size_t steps) {
  begin(Kind::ActionPrecondition, steps);
  copyAction(action, frame, parentTree);
  condition_ = failingConjunct(m_.actions[action].precondition, frame, eval);
}

void FailureExplainer::blocked(uint32_t action, const Value* args, uint32_t parentTree,
                               const HookBlock& why, size_t steps) {
  begin(Kind::Blocked, steps);
  copyAction(action, args, parentTree);
  block_ = why;
  condition_ = why.condition;
}

void FailureExplainer::socialRule(uint32_t action, const Value* args, uint32_t parentTree,
                                  const std::string* rule, size_t steps) {
  begin(Kind::SocialRule, steps);
  rule_ = rule;
  if (action != kNone) copyAction(action, args, parentTree);
}

void FailureExplainer::costBound(uint32_t action, const Value* args, uint32_t parentTree,
                                 double bound, size_t steps) {
  begin(Kind::CostBound, steps);
  copyAction(action, args, parentTree);
  bound_ = bound;
}

// ------------------------------------------------------------ text, after the search

std::string FailureExplainer::taskText(uint32_t task, uint32_t method, const Value* args,
                                       uint32_t argc) const {
  std::string s = m_.compoundTasks[task].name + "(";
  const auto* params = method < m_.methods.size() ? &m_.methods[method].params : nullptr;
  for (uint32_t k = 0; k < argc; ++k) {
    if (k) s += ", ";
    ValueType t = params && k < params->size() ? (*params)[k].type : ValueType::integer();
    s += m_.valueText(t, args[k]);
  }
  return s + ")";
}

std::string FailureExplainer::actionText() const {
  const ActionSchema& a = m_.actions[action_];
  std::string s = a.name + "(";
  for (size_t k = 0; k < a.params.size() && k < frame_.size(); ++k) {
    if (k) s += ", ";
    s += m_.valueText(a.params[k].type, frame_[k]);
  }
  return s + ")";
}

std::optional<FailureExplanation> FailureExplainer::explain() const {
  if (!have_) return std::nullopt;
  static const char* const kKinds[] = {"method_precondition", "binding",
                                       "action_precondition", "blocked",
                                       "social_rule",         "cost_bound"};
  FailureExplanation e;
  e.kind = kKinds[static_cast<int>(kind_)];
  e.actionsApplied = steps_;
  e.treeNodes = treeNodes_;
  for (const Enclosing& w : within_)
    e.within.push_back(taskText(w.task, w.method, taskArgs_.data() + w.argsBegin, w.argc));
  if (!within_.empty()) {
    e.task = e.within.front();
    const Enclosing& w = within_.front();
    if (w.method < m_.methods.size()) e.method = m_.methods[w.method].name;
    e.decomposition = w.decomposition;
    if (w.method < m_.methods.size() && w.decomposition >= 0 &&
        static_cast<size_t>(w.decomposition) < m_.methods[w.method].decompositions.size())
      e.decompositionName = m_.methods[w.method].decompositions[w.decomposition].name;
  }
  if (action_ != kNone) {
    e.action = actionText();
    const ActionSchema& a = m_.actions[action_];
    for (size_t k = 0; k < a.params.size() && k < frame_.size(); ++k)
      e.bindings.emplace_back(a.params[k].name, m_.valueText(a.params[k].type, frame_[k]));
  } else if (method_ != kNone) {
    const MethodSchema& ms = m_.methods[method_];
    // The parameters, then the decomposition's bindings made so far (not the slots of
    // quantified variables, which hold whatever their evaluation left there).
    auto show = [&](size_t k) {
      if (k < frame_.size() && k < ms.slotNames.size() && k < ms.slotTypes.size() &&
          frame_[k] != kNull)
        e.bindings.emplace_back(ms.slotNames[k], m_.valueText(ms.slotTypes[k], frame_[k]));
    };
    for (size_t k = 0; k < ms.params.size(); ++k) show(k);
    if (decomposition_ >= 0)
      for (const BindingSpec& b : ms.decompositions[decomposition_].bindings)
        if (b.slot >= ms.params.size()) show(b.slot);
  }
  SourceLoc where{};
  if (condition_ != kNone) {
    where = startOf(m_, condition_);
  } else if (kind_ == Kind::Binding) {
    where = m_.methods[method_].decompositions[decomposition_].bindings[binding_].loc;
  }
  e.condition = writtenAt(m_, where);
  e.location = locationText(m_, where);
  if (kind_ == Kind::Binding) {
    // HDDL places a method's free variable at the method: name the variable, its type and
    // its condition instead of the method's text.
    const BindingSpec& b = m_.methods[method_].decompositions[decomposition_].bindings[binding_];
    if (e.condition.compare(0, b.var.size(), b.var) != 0) {
      e.condition = b.var + " = SELECT(" + m_.types[b.type].name;
      if (b.condition != kNone) {
        SourceLoc at = startOf(m_, b.condition);
        e.condition += ", " + writtenAt(m_, at);
        e.location = locationText(m_, at);
      }
      e.condition += ")";
    }
  }
  if (kind_ == Kind::Blocked && block_.agent != kNone) {
    e.agent = m_.entities[block_.agent].name;
    if (block_.attr != kNone && block_.entity != kNone) {
      const AttributeInfo& attr = m_.attributes[block_.attr];
      e.fact = m_.entities[block_.entity].name + "." + attr.name;
      if (!attr.isSet) {
        e.believed =
            block_.believedUnknown ? "unknown" : m_.valueText(attr.valueType, block_.believed);
        e.actual = m_.valueText(attr.valueType, block_.actual);
      }
    }
  }
  if (rule_) e.rule = *rule_;
  for (const OtherDecomposition& o : alsoFailed_) {
    SourceLoc at = startOf(m_, o.condition);
    e.alsoFailed.push_back(
        {m_.methods[o.method].name, o.decomposition, writtenAt(m_, at), locationText(m_, at)});
  }
  e.message = message(e);
  return e;
}

std::string FailureExplainer::message(const FailureExplanation& e) const {
  std::string where = e.task.empty() ? std::string("the goal") : e.task;
  std::string method;
  if (!e.method.empty()) {
    method = "method " + e.method + ", decomposition " + std::to_string(e.decomposition);
    if (!e.decompositionName.empty()) method += " (" + e.decompositionName + ")";
  }
  std::string cond = e.condition.empty() ? "" : "`" + e.condition + "`";
  std::string loc = e.location.empty() ? "" : " (" + e.location + ")";
  std::string s = "deepest failure, after " + std::to_string(e.actionsApplied) +
                  (e.actionsApplied == 1 ? " action: " : " actions: ");
  std::string rule = e.rule.empty() ? std::string("(unnamed)") : e.rule;
  std::string in = e.task.empty() ? "" : " in " + e.task + (method.empty() ? "" : ", " + method);
  switch (kind_) {
    case Kind::MethodPrecondition:
      s += where + ", " + method + ": the precondition " + cond + " does not hold" + loc;
      for (const auto& o : e.alsoFailed)
        s += "; " + (o.method == e.method ? "" : "method " + o.method + ", ") + "decomposition " +
             std::to_string(o.decomposition) + ": `" + o.condition + "`" +
             (o.location.empty() ? "" : " (" + o.location + ")");
      break;
    case Kind::Binding:
      s += where + ", " + method + ": no value satisfies " + cond + loc;
      break;
    case Kind::ActionPrecondition:
      s += e.action + in + ": the precondition " + cond + " does not hold" + loc;
      break;
    case Kind::Blocked:
      if (e.agent.empty()) {
        s += e.action + in + ": rejected by a planning extension (geometry or beliefs)";
        break;
      }
      s += e.action + in + ": not applicable in the beliefs of " + e.agent;
      if (!cond.empty()) s += ": " + cond + " does not hold for " + e.agent + loc;
      if (!e.fact.empty()) {
        s +=
            "; " + e.agent +
            (e.believed == "unknown"
                 ? " does not know " + e.fact
                 : " believes " + e.fact + (e.believed.empty() ? " wrongly" : " is " + e.believed));
        if (!e.actual.empty()) s += " (the world: " + e.actual + ")";
      }
      break;
    case Kind::SocialRule:
      if (e.action.empty())
        s += "the hard social rule " + rule + " rejects the complete plan";
      else
        s += e.action + in + ": the hard social rule " + rule + " rejects the plan so far";
      break;
    case Kind::CostBound:
      char bound[32];
      std::snprintf(bound, sizeof bound, "%g", bound_);
      s += e.action + in + ": the cost would reach the bound " + bound;
      break;
  }
  return s;
}

}  // namespace hatp::engine
