#include "hatp/plan_io.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>

namespace hatp {

using nlohmann::json;

json valueToJson(const Model& model, ValueType type, Value v) {
  if (v == kNull) return nullptr;
  switch (type.kind) {
    case BaseKind::Int: return v;
    case BaseKind::Bool: return v != 0;
    case BaseKind::Number: return std::bit_cast<double>(v);
    case BaseKind::String:
      return v >= 0 && static_cast<size_t>(v) < model.symbols.size() ? json(model.symbols[v]) : json();
    case BaseKind::Entity:
      return v >= 0 && static_cast<size_t>(v) < model.entities.size() ? json(model.entities[v].name)
                                                                    : json();
    case BaseKind::Void: return nullptr;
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

static json number(double d) {
  if (std::floor(d) == d && std::fabs(d) < 9e15) return static_cast<int64_t>(d);
  return d;
}

json statsToJson(const SearchStats& s) {
  return {{"nodes", s.nodes},
          {"backtracks", s.backtracks},
          {"plans_found", s.plansFound},
          {"pruned_by_bound", s.prunedByBound},
          {"rejected_by_rules", s.rejectedByJudge},
          {"max_depth", s.maxDepth},
          {"depth_bound_hit", s.depthBoundHit},
          {"loop_prunes", s.loopPrunes},
          {"ancestor_prunes", s.ancestorPrunes},
          {"cache_hits", s.cacheHits},
          {"restarts", s.restarts},
          {"time_ms", s.milliseconds},
          {"first_plan_ms", s.firstPlanMilliseconds < 0 ? json() : json(s.firstPlanMilliseconds)}};
}

// The trees below are built by moving each finished part into its parent: nlohmann's
// initializer lists copy their elements, which made this the server's largest cost per plan.
json planToJson(const Model& model, const Plan& plan) {
  json actions = json::array();
  actions.get_ref<json::array_t&>().reserve(plan.actions.size());
  for (size_t i = 0; i < plan.actions.size(); ++i) {
    const PlanAction& a = plan.actions[i];
    const ActionSchema& schema = model.actions[a.action];
    json args = json::array();
    for (size_t k = 0; k < a.args.size(); ++k)
      args.push_back(valueToJson(model, schema.params[k].type, a.args[k]));
    json item = json::object();
    item["id"] = i;
    item["name"] = schema.name;
    item["args"] = std::move(args);
    item["agents"] = actionAgents(model, a);
    item["cost"] = number(a.cost);
    item["duration"] = number(a.duration);
    if (!a.attachments.empty()) {
      json att = json::array();
      for (const auto& at : a.attachments) att.push_back(json::parse(at->toJson(), nullptr, false));
      item["attachments"] = std::move(att);
    }
    if (a.alternative) item["alternative"] = a.alternative;
    actions.push_back(std::move(item));
  }
  json nodes = json::array();
  nodes.get_ref<json::array_t&>().reserve(plan.tree.size());
  for (size_t i = 0; i < plan.tree.size(); ++i) {
    const PlanTreeNode& n = plan.tree[i];
    json node = json::object();
    node["id"] = i;
    json args = json::array();
    if (n.primitive) {
      const ActionSchema& schema = model.actions[n.task];
      node["task"] = schema.name;
      for (size_t k = 0; k < n.args.size(); ++k)
        args.push_back(valueToJson(model, schema.params[k].type, n.args[k]));
      node["args"] = std::move(args);
      node["action"] = n.action;
    } else {
      const MethodSchema& ms = model.methods[n.method];
      node["task"] = ms.name;
      for (size_t k = 0; k < n.args.size() && k < ms.params.size(); ++k)
        args.push_back(valueToJson(model, ms.params[k].type, n.args[k]));
      node["args"] = std::move(args);
      const auto& methods = model.compoundTasks[n.task].methods;
      node["method"] = ms.name;
      node["method_index"] = static_cast<uint64_t>(
          std::find(methods.begin(), methods.end(), n.method) - methods.begin());
      node["decomposition"] = n.decomposition;
      if (n.decomposition >= 0 && !ms.decompositions[n.decomposition].name.empty())
        node["method_name"] = ms.decompositions[n.decomposition].name;
      json bindings = json::object();
      if (n.decomposition >= 0) {
        for (const auto& b : ms.decompositions[n.decomposition].bindings)
          if (b.slot < n.frame.size())
            bindings[b.var] = valueToJson(model, ValueType::entity(b.type), n.frame[b.slot]);
      }
      node["bindings"] = std::move(bindings);
      node["children"] = n.children;
    }
    if (n.parent != kNone) node["parent"] = n.parent;
    nodes.push_back(std::move(node));
  }
  json tree = json::object();
  tree["roots"] = plan.roots;
  tree["nodes"] = std::move(nodes);
  json out = json::object();
  out["cost"] = number(plan.cost + plan.penalty);
  out["action_cost"] = number(plan.cost);
  out["penalty"] = number(plan.penalty);
  out["actions"] = std::move(actions);
  out["tree"] = std::move(tree);
  return out;
}

json resultToJson(const Model& model, const SearchResult& result) {
  json out = result.plan ? planToJson(model, *result.plan) : json::object();
  out["status"] = statusName(result.status);
  if (!result.plan) {
    out["cost"] = nullptr;
    out["actions"] = json::array();
    out["tree"] = {{"roots", json::array()}, {"nodes", json::array()}};
  }
  if (!result.error.empty()) out["error"] = result.error;
  out["stats"] = statsToJson(result.stats);
  return out;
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
  if (result.plan) {
    const Plan& p = *result.plan;
    char buf[256];
    for (size_t i = 0; i < p.actions.size(); ++i) {
      const PlanAction& a = p.actions[i];
      std::string agents;
      for (const auto& name : actionAgents(model, a)) agents += (agents.empty() ? "" : ",") + name;
      std::snprintf(buf, sizeof buf, "%3zu  %-40s cost %-6g agents %s\n", i, actionText(model, a).c_str(),
                    a.cost, agents.c_str());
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
  std::snprintf(buf, sizeof buf, "nodes: %llu  backtracks: %llu  plans found: %llu  time: %.3f ms\n",
                static_cast<unsigned long long>(result.stats.nodes),
                static_cast<unsigned long long>(result.stats.backtracks),
                static_cast<unsigned long long>(result.stats.plansFound), result.stats.milliseconds);
  out += buf;
  if (result.stats.depthBoundHit) out += "note: the depth bound cut some branches (recursion)\n";
  return out;
}

}  // namespace hatp
