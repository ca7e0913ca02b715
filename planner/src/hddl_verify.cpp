// The IPC 2020 plan format read back into the verifier's tree JSON. See hatp/hddl_verify.hpp.
#include "hatp/hddl_verify.hpp"

#include <charconv>
#include <stdexcept>
#include <unordered_map>
#include <vector>

#include "hatp/hddl.hpp"

namespace hatp {

using nlohmann::json;

namespace {

struct Line {
  size_t number;
  std::vector<std::string_view> tokens;
};

std::vector<std::string_view> tokens(std::string_view s) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r')) ++i;
    size_t b = i;
    while (i < s.size() && s[i] != ' ' && s[i] != '\t' && s[i] != '\r') ++i;
    if (i > b) out.push_back(s.substr(b, i - b));
  }
  return out;
}

[[noreturn]] void bad(size_t line, const std::string& message) {
  throw std::invalid_argument("line " + std::to_string(line) + ": " + message);
}

uint64_t parseId(const Line& l, std::string_view t) {
  uint64_t v = 0;
  auto [p, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (ec != std::errc() || p != t.data() + t.size())
    bad(l.number, "expected a step id (a number), found '" + std::string(t) + "'");
  return v;
}

// An argument as the verifier reads it: entity names and strings as strings, numbers as numbers.
json argJson(std::string_view t, ValueType type) {
  if (type.kind == BaseKind::Int || type.kind == BaseKind::Number || type.kind == BaseKind::Bool) {
    if (type.kind == BaseKind::Bool && (t == "true" || t == "false")) return t == "true";
    int64_t v = 0;
    auto [p, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
    if (ec == std::errc() && p == t.data() + t.size()) return v;
  }
  return std::string(t);
}

class Reader {
 public:
  Reader(const Model& m, const Goal& goal) : m_(m), goal_(goal) {}

  json read(std::string_view text) {
    std::vector<Line> lines;
    bool begun = false, ended = false;
    size_t number = 0, beginLine = 0;
    for (size_t pos = 0; pos <= text.size() && !ended;) {
      size_t end = text.find('\n', pos);
      if (end == std::string_view::npos) end = text.size();
      std::string_view line = text.substr(pos, end - pos);
      pos = end + 1;
      ++number;
      auto t = tokens(line);
      if (t.empty()) continue;
      if (!begun) {
        if (t.size() == 1 && t[0] == "==>") begun = true, beginLine = number;
        continue;
      }
      if (t.size() == 1 && t[0] == "<==") {
        ended = true;
        break;
      }
      lines.push_back({number, std::move(t)});
      if (end == text.size()) break;
    }
    if (!begun) bad(1, "no '==>' line: not an IPC plan");
    if (!ended) bad(number, "no '<==' line after the '==>' of line " + std::to_string(beginLine));

    size_t i = 0;
    for (; i < lines.size() && lines[i].tokens[0] != "root"; ++i) action(lines[i]);
    if (i == lines.size()) bad(number, "no 'root' line");
    const Line& rootLine = lines[i];
    std::vector<uint64_t> roots;
    for (size_t k = 1; k < rootLine.tokens.size(); ++k) roots.push_back(parseId(rootLine, rootLine.tokens[k]));
    for (++i; i < lines.size(); ++i) decomposition(lines[i]);
    // A tree: every step is used once, as a root or as one decomposition's child (so no cycle
    // can be reached from the roots, and the replay ends).
    std::unordered_map<uint64_t, size_t> usedAt;
    for (uint64_t r : roots) {
      if (!ids_.count(r)) bad(rootLine.number, "root " + std::to_string(r) + " is not a step of the plan");
      if (!usedAt.emplace(r, rootLine.number).second)
        bad(rootLine.number, "step " + std::to_string(r) + " is a root twice");
    }
    for (const auto& [id, line] : childRefs_) {
      if (!ids_.count(id)) bad(line, "child " + std::to_string(id) + " is not a step of the plan");
      if (auto [it, fresh] = usedAt.emplace(id, line); !fresh)
        bad(line, "step " + std::to_string(id) + " is already used on line " + std::to_string(it->second));
    }
    return assemble(roots, rootLine.number);
  }

 private:
  void addNode(const Line& l, uint64_t id, json node) {
    if (!ids_.emplace(id, nodes_.size()).second) bad(l.number, "step id " + std::to_string(id) + " is used twice");
    node["id"] = id;
    nodes_.push_back(std::move(node));
    if (id >= nextId_) nextId_ = id + 1;
  }

  // `id name args...`
  void action(const Line& l) {
    const auto& t = l.tokens;
    if (t.size() < 2) bad(l.number, "expected an action line 'id name args...'");
    uint64_t id = parseId(l, t[0]);
    std::string name(t[1]);
    uint32_t a = isHiddenName(name) ? kNone : m_.findAction(name);
    if (a == kNone) bad(l.number, "unknown action '" + name + "'");
    const ActionSchema& s = m_.actions[a];
    if (t.size() - 2 != s.params.size())
      bad(l.number, "action '" + name + "' takes " + std::to_string(s.params.size()) + " arguments, " +
                        std::to_string(t.size() - 2) + " given");
    json args = json::array();
    for (size_t k = 2; k < t.size(); ++k) args.push_back(argJson(t[k], s.params[k - 2].type));
    addNode(l, id, {{"task", name}, {"args", args}, {"action", actions_.size()}});
    actions_.push_back({{"name", name}, {"args", args}});
  }

  // `id task args... -> method children...`
  void decomposition(const Line& l) {
    const auto& t = l.tokens;
    size_t arrow = 0;
    while (arrow < t.size() && t[arrow] != "->") ++arrow;
    if (arrow < 2 || arrow + 1 >= t.size())
      bad(l.number, "expected a decomposition line 'id task args... -> method children...'");
    uint64_t id = parseId(l, t[0]);
    std::string task(t[1]);
    auto arity = static_cast<uint32_t>(arrow - 2);
    uint32_t c = isHiddenName(task) ? kNone : m_.findCompound(task, arity);
    if (c == kNone)
      bad(l.number, m_.findAction(task) != kNone
                        ? "'" + task + "' is an action: only abstract tasks are decomposed"
                        : "unknown abstract task '" + task + "' with " + std::to_string(arity) + " arguments");
    const CompoundTask& ct = m_.compoundTasks[c];
    std::string method(t[arrow + 1]);
    int64_t mi = -1, di = -1;
    size_t index = 0;  // HATP methods have no names: task_N counts the decompositions
    for (size_t k = 0; k < ct.methods.size() && mi < 0; ++k) {
      const MethodSchema& ms = m_.methods[ct.methods[k]];
      for (size_t d = 0; d < ms.decompositions.size(); ++d, ++index)
        if (ms.decompositions[d].name == method ||
            (ms.decompositions[d].name.empty() && method == ms.name + "_" + std::to_string(index))) {
          mi = static_cast<int64_t>(k);
          di = static_cast<int64_t>(d);
          break;
        }
      if (mi < 0 && method == ms.name + "_achieved" && ms.goal != kNone) mi = static_cast<int64_t>(k);
    }
    if (mi < 0 || isHiddenName(method))
      bad(l.number, "task '" + task + "' has no method '" + method + "'");
    const auto& params = m_.methods[ct.methods[static_cast<size_t>(mi)]].params;
    json args = json::array();
    for (size_t k = 2; k < arrow; ++k)
      args.push_back(argJson(t[k], k - 2 < params.size() ? params[k - 2].type : ValueType::integer()));
    json children = json::array();
    for (size_t k = arrow + 2; k < t.size(); ++k) {
      uint64_t child = parseId(l, t[k]);
      children.push_back(child);
      childRefs_.emplace_back(child, l.number);
    }
    addNode(l, id, {{"task", task}, {"args", args}, {"method_index", static_cast<uint64_t>(mi)}, {"decomposition", di},
                    {"children", children}});
  }

  // The goal's tasks: visible ones are the IPC roots in order; a hidden `__top` takes all of
  // them as its children; a hidden `__goal` action runs last.
  json assemble(const std::vector<uint64_t>& ipcRoots, size_t rootLine) {
    json roots = json::array();
    size_t r = 0;
    for (const GoalTask& g : goal_) {
      std::string name = g.primitive ? m_.actions[g.id].name : m_.compoundTasks[g.id].name;
      if (!isHiddenName(name)) {
        if (r >= ipcRoots.size())
          bad(rootLine, "the root line names " + std::to_string(ipcRoots.size()) +
                            " tasks, fewer than the problem's initial task network");
        roots.push_back(ipcRoots[r++]);
        continue;
      }
      uint64_t id = nextId_++;
      json args = json::array();
      const std::vector<ParamInfo>& params =
          g.primitive ? m_.actions[g.id].params : m_.methods[m_.compoundTasks[g.id].methods[0]].params;
      for (size_t k = 0; k < g.args.size(); ++k) args.push_back(valueJson(params[k].type, g.args[k]));
      if (g.primitive) {
        nodes_.push_back({{"id", id}, {"task", name}, {"args", args}, {"action", actions_.size()}});
        actions_.push_back({{"name", name}, {"args", args}});
      } else {
        json children = json::array();
        for (; r < ipcRoots.size(); ++r) children.push_back(ipcRoots[r]);
        nodes_.push_back({{"id", id}, {"task", name}, {"args", args}, {"method_index", uint64_t(0)},
                          {"decomposition", 0}, {"children", children}});
      }
      roots.push_back(id);
    }
    if (r < ipcRoots.size())
      bad(rootLine, "the root line names " + std::to_string(ipcRoots.size()) +
                        " tasks, more than the problem's initial task network");
    return {{"actions", actions_}, {"tree", {{"roots", roots}, {"nodes", nodes_}}}};
  }

  json valueJson(ValueType type, Value v) const {
    if (v == kNull) return nullptr;
    if (type.kind == BaseKind::Entity) return m_.entities[static_cast<size_t>(v)].name;
    return v;
  }

  const Model& m_;
  const Goal& goal_;
  json actions_ = json::array();
  std::vector<json> nodes_;
  std::unordered_map<uint64_t, size_t> ids_;
  std::vector<std::pair<uint64_t, size_t>> childRefs_;
  uint64_t nextId_ = 0;
};

}  // namespace

json ipcPlanToJson(const Model& model, const Goal& goal, std::string_view text) {
  Reader r(model, goal);
  return r.read(text);
}

VerifyResult verifyIpcPlan(const Model& model, const Goal& goal, std::string_view text) {
  json plan;
  try {
    plan = ipcPlanToJson(model, goal, text);
  } catch (const std::invalid_argument& e) {
    VerifyResult r;
    r.violation = e.what();
    return r;
  }
  State initial(model);
  VerifyOptions options;
  options.inferBindings = true;
  return verifyPlan(model, initial, goal, plan, options);
}

}  // namespace hatp
