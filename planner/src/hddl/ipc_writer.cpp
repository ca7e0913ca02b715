// The IPC 2020 plan format of a plan (hatp/hddl.hpp, planToIpc): actions, then the
// decomposition tree without the hidden (`__`) tasks and actions.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "hatp/hddl.hpp"

namespace hatp {

std::string planToIpc(const Model& model, const Plan& plan) {
  const size_t n = plan.tree.size();
  std::vector<int64_t> id(n, -1);
  int64_t next = 0;
  auto hidden = [&](const PlanTreeNode& node) {
    return isHiddenName(node.primitive ? model.actions[node.task].name
                                       : model.compoundTasks[node.task].name);
  };
  for (const PlanAction& a : plan.actions)
    if (a.treeNode < n && !isHiddenName(model.actions[a.action].name)) id[a.treeNode] = next++;
  for (size_t i = 0; i < n; ++i)
    if (!plan.tree[i].primitive && !hidden(plan.tree[i])) id[i] = next++;

  auto argsText = [&](const std::vector<ParamInfo>& params, const std::vector<Value>& args) {
    std::string s;
    for (size_t k = 0; k < args.size(); ++k) {
      ValueType t = k < params.size() ? params[k].type : ValueType::integer();
      s.append(" ").append(model.valueText(t, args[k]));
    }
    return s;
  };
  // The visible nodes standing for `node`: itself, or a hidden task's visible descendants.
  std::function<void(uint32_t, std::string&, int)> visible = [&](uint32_t node, std::string& out,
                                                                 int depth) {
    if (node >= n || depth > 100000) return;
    if (id[node] >= 0) {
      out += ' ';
      out += std::to_string(id[node]);
      return;
    }
    if (plan.tree[node].primitive) return;
    for (uint32_t c : plan.tree[node].children) visible(c, out, depth + 1);
  };

  std::string out = "==>\n";
  for (const PlanAction& a : plan.actions) {
    if (a.treeNode >= n || id[a.treeNode] < 0) continue;
    const ActionSchema& s = model.actions[a.action];
    out += std::to_string(id[a.treeNode]) + " " + s.name + argsText(s.params, a.args) + "\n";
  }
  out += "root";
  for (uint32_t r : plan.roots) visible(r, out, 0);
  out += "\n";
  for (size_t i = 0; i < n; ++i) {
    const PlanTreeNode& node = plan.tree[i];
    if (node.primitive || id[i] < 0) continue;
    const MethodSchema& ms = model.methods[node.method];
    std::string method;
    if (node.decomposition >= 0 &&
        static_cast<size_t>(node.decomposition) < ms.decompositions.size() &&
        !ms.decompositions[node.decomposition].name.empty()) {
      method = ms.decompositions[node.decomposition].name;
    } else {
      // HATP methods have no names: number the compound's decompositions.
      const auto& methods = model.compoundTasks[node.task].methods;
      size_t index = 0;
      for (uint32_t m : methods) {
        if (m == node.method) break;
        index += model.methods[m].decompositions.size();
      }
      method = node.decomposition < 0 ? ms.name + "_achieved"
                                      : ms.name + "_" + std::to_string(index + node.decomposition);
    }
    std::string line = std::to_string(id[i]) + " " + model.compoundTasks[node.task].name +
                       argsText(ms.params, node.args) + " -> " + method;
    for (uint32_t c : node.children) visible(c, line, 0);
    out += line + "\n";
  }
  out += "<==\n";
  return out;
}

}  // namespace hatp
