#include "hatp/plan_io.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>

#include "hatp/json_text.hpp"

namespace hatp {

using nlohmann::json;

json valueToJson(const Model& model, ValueType type, Value v) {
  if (v == kNull) return nullptr;
  switch (type.kind) {
    case BaseKind::Int:
      return v;
    case BaseKind::Bool:
      return v != 0;
    case BaseKind::Number:
      return std::bit_cast<double>(v);
    case BaseKind::String:
      return v >= 0 && static_cast<size_t>(v) < model.symbols.size() ? json(model.symbols[v])
                                                                     : json();
    case BaseKind::Entity:
      return v >= 0 && static_cast<size_t>(v) < model.entities.size() ? json(model.entities[v].name)
                                                                      : json();
    case BaseKind::Void:
      return nullptr;
  }
  return nullptr;
}

std::vector<std::string> actionAgents(const Model& model, const PlanAction& action) {
  std::vector<std::string> agents;
  for (uint32_t p : model.actions[action.action].agentParams) {
    Value v = action.args[p];
    if (v != kNull) agents.push_back(model.entities[v].name);
  }
  return agents;
}

namespace {

void writeValue(JsonText& w, const Model& model, ValueType type, Value v) {
  if (v == kNull) {
    w.null();
    return;
  }
  switch (type.kind) {
    case BaseKind::Int:
      w.integer(v);
      return;
    case BaseKind::Bool:
      w.boolean(v != 0);
      return;
    case BaseKind::Number:
      w.number(std::bit_cast<double>(v));
      return;
    case BaseKind::String:
      if (v >= 0 && static_cast<size_t>(v) < model.symbols.size())
        w.string(model.symbols[v]);
      else
        w.null();
      return;
    case BaseKind::Entity:
      if (v >= 0 && static_cast<size_t>(v) < model.entities.size())
        w.string(model.entities[v].name);
      else
        w.null();
      return;
    case BaseKind::Void:
      w.null();
      return;
  }
  w.null();
}

// Members in the order nlohmann writes them (sorted), so the text is what dump() gave.
void writeActionMembers(JsonText& w, const Model& model, const PlanAction& a, size_t id) {
  const ActionSchema& schema = model.actions[a.action];
  w.key("agents").beginArray();
  for (uint32_t p : schema.agentParams)
    if (a.args[p] != kNull) w.string(model.entities[a.args[p]].name);
  w.endArray();
  if (a.alternative) w.key("alternative").integer(a.alternative);
  w.key("args").beginArray();
  for (size_t k = 0; k < a.args.size(); ++k) writeValue(w, model, schema.params[k].type, a.args[k]);
  w.endArray();
  if (!a.attachments.empty()) {
    w.key("attachments").beginArray();
    for (const auto& at : a.attachments) w.raw(at->toJson());
    w.endArray();
  }
  w.key("cost").number(a.cost);
  w.key("duration").number(a.duration);
  w.key("id").integer(id);
  w.key("name").string(schema.name);
}

void writeNode(JsonText& w, const Model& model, const PlanTreeNode& n, size_t id) {
  w.beginObject();
  if (n.primitive) {
    const ActionSchema& schema = model.actions[n.task];
    w.key("action").integer(n.action);
    w.key("args").beginArray();
    for (size_t k = 0; k < n.args.size(); ++k)
      writeValue(w, model, schema.params[k].type, n.args[k]);
    w.endArray();
    w.key("id").integer(id);
    if (n.parent != kNone) w.key("parent").integer(n.parent);
    w.key("task").string(schema.name);
  } else {
    const MethodSchema& ms = model.methods[n.method];
    w.key("args").beginArray();
    for (size_t k = 0; k < n.args.size() && k < ms.params.size(); ++k)
      writeValue(w, model, ms.params[k].type, n.args[k]);
    w.endArray();
    // Bindings by variable name, sorted like an nlohmann object (a repeated name keeps its
    // last value there too).
    std::vector<std::pair<std::string_view, size_t>> bound;
    if (n.decomposition >= 0) {
      const auto& bindings = ms.decompositions[n.decomposition].bindings;
      for (size_t b = 0; b < bindings.size(); ++b)
        if (bindings[b].slot < n.frame.size()) bound.emplace_back(bindings[b].var, b);
      std::stable_sort(bound.begin(), bound.end(),
                       [](const auto& x, const auto& y) { return x.first < y.first; });
    }
    w.key("bindings").beginObject();
    for (size_t i = 0; i < bound.size(); ++i) {
      if (i + 1 < bound.size() && bound[i + 1].first == bound[i].first) continue;
      const auto& b = ms.decompositions[n.decomposition].bindings[bound[i].second];
      w.key(b.var);
      writeValue(w, model, ValueType::entity(b.type), n.frame[b.slot]);
    }
    w.endObject();
    w.key("children").beginArray();
    for (auto c : n.children) w.integer(c);
    w.endArray();
    w.key("decomposition").integer(n.decomposition);
    w.key("id").integer(id);
    const auto& methods = model.compoundTasks[n.task].methods;
    w.key("method").string(ms.name);
    w.key("method_index")
        .integer(static_cast<uint64_t>(std::find(methods.begin(), methods.end(), n.method) -
                                       methods.begin()));
    if (n.decomposition >= 0 && !ms.decompositions[n.decomposition].name.empty())
      w.key("method_name").string(ms.decompositions[n.decomposition].name);
    if (n.parent != kNone) w.key("parent").integer(n.parent);
    w.key("task").string(ms.name);
  }
  w.endObject();
}

}  // namespace

void writeStats(JsonText& w, const SearchStats& s) {
  w.beginObject();
  w.key("ancestor_prunes").integer(s.ancestorPrunes);
  w.key("backtracks").integer(s.backtracks);
  w.key("bound_prunes").integer(s.boundPrunes);
  w.key("cache_hits").integer(s.cacheHits);
  w.key("depth_bound_hit").boolean(s.depthBoundHit);
  w.key("duplicate_entries").integer(s.duplicateEntries);
  w.key("duplicate_prunes").integer(s.duplicatePrunes);
  w.key("duplicate_table_full").boolean(s.duplicateTableFull);
  w.key("failed_task_prunes").integer(s.failedTaskPrunes);
  w.key("first_plan_ms");
  if (s.firstPlanMilliseconds < 0)
    w.null();
  else
    w.number(s.firstPlanMilliseconds);
  w.key("failure_records").integer(s.failureRecords);
  w.key("goal_prunes").integer(s.goalPrunes);
  w.key("loop_prunes").integer(s.loopPrunes);
  // +infinity (no plan exists) has no JSON number: null.
  w.key("lower_bound");
  if (std::isinf(s.lowerBound))
    w.null();
  else
    w.number(s.lowerBound);
  w.key("max_depth").integer(s.maxDepth);
  w.key("methods_reordered").integer(s.methodsReordered);
  w.key("nodes").integer(s.nodes);
  w.key("plans_found").integer(s.plansFound);
  w.key("pruned_by_bound").integer(s.prunedByBound);
  w.key("rejected_by_rules").integer(s.rejectedByJudge);
  w.key("restarts").integer(s.restarts);
  w.key("time_ms").number(s.milliseconds);
  w.endObject();
}

void writePlanMembers(JsonText& w, const Model& model, const Plan& plan) {
  w.key("action_cost").number(plan.cost);
  w.key("actions").beginArray();
  for (size_t i = 0; i < plan.actions.size(); ++i) {
    w.beginObject();
    writeActionMembers(w, model, plan.actions[i], i);
    w.endObject();
  }
  w.endArray();
  w.key("cost").number(plan.cost + plan.penalty);
  w.key("penalty").number(plan.penalty);
  w.key("tree").beginObject();
  w.key("nodes").beginArray();
  for (size_t i = 0; i < plan.tree.size(); ++i) writeNode(w, model, plan.tree[i], i);
  w.endArray();
  w.key("roots").beginArray();
  for (auto r : plan.roots) w.integer(r);
  w.endArray();
  w.endObject();
}

// "explanation": where the search failed deepest; members that do not apply are left out.
static void writeExplanation(JsonText& w, const FailureExplanation& e) {
  w.key("explanation").beginObject();
  auto text = [&](const char* key, const std::string& value) {
    if (!value.empty()) w.key(key).string(value);
  };
  text("action", e.action);
  if (!e.alsoFailed.empty()) {
    w.key("also_failed").beginArray();
    for (const auto& o : e.alsoFailed) {
      w.beginObject();
      w.key("condition").string(o.condition);
      w.key("decomposition").integer(o.decomposition);
      w.key("location").string(o.location);
      w.key("method").string(o.method);
      w.endObject();
    }
    w.endArray();
  }
  text("actual", e.actual);
  text("agent", e.agent);
  text("believed", e.believed);
  if (!e.bindings.empty()) {
    w.key("bindings").beginObject();
    for (const auto& [name, value] : e.bindings) w.key(name).string(value);
    w.endObject();
  }
  text("condition", e.condition);
  if (!e.method.empty()) w.key("decomposition").integer(e.decomposition);
  text("decomposition_name", e.decompositionName);
  w.key("depth").beginObject();
  w.key("actions").integer(e.actionsApplied);
  w.key("tree_nodes").integer(e.treeNodes);
  w.endObject();
  text("fact", e.fact);
  w.key("kind").string(e.kind);
  text("location", e.location);
  text("rule", e.rule);
  w.key("message").string(e.message);
  text("method", e.method);
  text("task", e.task);
  w.key("within").beginArray();
  for (const auto& t : e.within) w.string(t);
  w.endArray();
  w.endObject();
}

void writeResultMembers(JsonText& w, const Model& model, const SearchResult& result) {
  if (result.plan) {
    writePlanMembers(w, model, *result.plan);
  } else {
    w.key("actions").beginArray().endArray();
    w.key("cost").null();
    w.key("tree").beginObject();
    w.key("nodes").beginArray().endArray();
    w.key("roots").beginArray().endArray();
    w.endObject();
  }
  if (!result.error.empty()) w.key("error").string(result.error);
  if (result.explanation) writeExplanation(w, *result.explanation);
  w.key("stats");
  writeStats(w, result.stats);
  w.key("status").string(statusName(result.status));
}

json statsToJson(const SearchStats& s) {
  std::string text;
  JsonText w(text);
  writeStats(w, s);
  return json::parse(text);
}

json planToJson(const Model& model, const Plan& plan) {
  return json::parse(jsonObjectText([&](JsonText& w) { writePlanMembers(w, model, plan); }));
}

json resultToJson(const Model& model, const SearchResult& result) {
  return json::parse(jsonObjectText([&](JsonText& w) { writeResultMembers(w, model, result); }));
}

std::string actionText(const Model& model, const PlanAction& a) {
  const ActionSchema& schema = model.actions[a.action];
  std::string s = schema.name + "(";
  for (size_t k = 0; k < a.args.size(); ++k) {
    if (k) s += ", ";
    s += model.valueText(schema.params[k].type, a.args[k]);
  }
  return s + ")";
}

std::string resultToText(const Model& model, const SearchResult& result) {
  std::string out = "status: " + std::string(statusName(result.status)) + "\n";
  if (!result.error.empty()) out += "error: " + result.error + "\n";
  if (result.explanation) {
    const FailureExplanation& e = *result.explanation;
    out += "why: " + e.message + "\n";
    // The enclosing tasks, a recursion's repeats counted once.
    for (size_t i = 1, n; i < e.within.size(); i += n) {
      for (n = 1; i + n < e.within.size() && e.within[i + n] == e.within[i];) ++n;
      out +=
          "  within " + e.within[i] + (n > 1 ? " (" + std::to_string(n) + " levels)" : "") + "\n";
    }
  }
  if (result.plan) {
    const Plan& p = *result.plan;
    char buf[256];
    for (size_t i = 0; i < p.actions.size(); ++i) {
      const PlanAction& a = p.actions[i];
      std::string agents;
      for (const auto& name : actionAgents(model, a)) agents += (agents.empty() ? "" : ",") + name;
      std::snprintf(buf, sizeof buf, "%3zu  %-40s cost %-6g agents %s\n", i,
                    actionText(model, a).c_str(), a.cost, agents.c_str());
      out += buf;
    }
    std::snprintf(buf, sizeof buf, "cost: %g", p.cost + p.penalty);
    out += buf;
    if (p.penalty) {
      std::snprintf(buf, sizeof buf, " (actions %g + penalties %g)", p.cost, p.penalty);
      out += buf;
    }
    out += "\n";
  }
  char buf[200];
  std::snprintf(
      buf, sizeof buf, "nodes: %llu  backtracks: %llu  plans found: %llu  time: %.3f ms\n",
      static_cast<unsigned long long>(result.stats.nodes),
      static_cast<unsigned long long>(result.stats.backtracks),
      static_cast<unsigned long long>(result.stats.plansFound), result.stats.milliseconds);
  out += buf;
  if (result.plan) {
    // The optimality gap: how much cheaper than this plan the optimum can be at most.
    double total = result.plan->cost + result.plan->penalty, lb = result.stats.lowerBound;
    std::snprintf(buf, sizeof buf, "lower bound: %g (optimality gap %g)\n", lb,
                  std::max(0.0, total - lb));
    out += buf;
  }
  if (result.stats.depthBoundHit) out += "note: the depth bound cut some branches (recursion)\n";
  return out;
}

}  // namespace hatp
