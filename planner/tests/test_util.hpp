#pragma once
// Helpers for planner tests: compile text, plan, read results.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <random>
#include <set>
#include <sstream>
#include <string>

#include "hatp/eval.hpp"
#include "hatp/model.hpp"
#include "hatp/plan_io.hpp"
#include "hatp/search.hpp"

namespace hatp::test {

inline std::string readSource(const std::string& relative) {
  std::ifstream in(std::string(HATP_SOURCE_DIR) + "/" + relative, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline std::shared_ptr<const Model> compile(const std::string& domain,
                                            const std::string& state = "",
                                            std::vector<std::string> functions = {},
                                            const FunctionRegistry& registry = FunctionRegistry()) {
  ModelInput in;
  in.domainName = "test.hatp";
  in.domainText = domain;
  if (!state.empty()) in.states.push_back({"state.hatp", state});
  in.functionBindings = std::move(functions);
  return compileModel(in, registry);
}

// The first error message of compiling, or "" when it compiles.
inline std::string compileError(const std::string& domain, const std::string& state = "") {
  try {
    compile(domain, state);
  } catch (const DiagnosticError& e) {
    for (const auto& d : e.diagnostics())
      if (d.severity == Severity::Error) return d.format();
  }
  return "";
}

inline SearchOptions firstMode() {
  SearchOptions o;
  o.mode = SearchMode::First;
  return o;
}

inline SearchResult plan(const Model& model, const std::string& goal, SearchOptions options = {}) {
  State state(model);
  return search(model, state, compileGoal(model, goal), options);
}

// "Name(a, b) Name2(c)" for a plan's actions.
inline std::string actionsText(const Model& model, const SearchResult& r) {
  std::string s;
  if (!r.plan) return "<no plan>";
  for (const auto& a : r.plan->actions) s += (s.empty() ? "" : " ") + actionText(model, a);
  return s;
}

// Every plan of mode All, in the order the search finds them.
inline std::vector<std::string> allPlans(const Model& m, const std::string& goal) {
  std::vector<std::string> plans;
  SearchOptions o;
  o.mode = SearchMode::All;
  o.onPlan = [&](const Plan& p) {
    std::string s;
    for (const auto& a : p.actions) s += (s.empty() ? "" : " ") + actionText(m, a);
    plans.push_back(s);
  };
  plan(m, goal, o);
  return plans;
}

// The random-plan domains' entities: agents A1.., locations L1.., objects O1...
inline std::string randomEntities(int agents, int locs, int objs) {
  std::string s;
  for (int i = 1; i <= agents; ++i) s += "A" + std::to_string(i) + " = new Agent;\n";
  for (int i = 1; i <= locs; ++i) s += "L" + std::to_string(i) + " = new Loc;\n";
  for (int i = 1; i <= objs; ++i) s += "O" + std::to_string(i) + " = new Obj;\n";
  return s;
}

// Their facts: each agent somewhere with a speed of 1 to 3, each object in a location's items.
inline std::string randomFacts(int agents, int locs, int objs) {
  std::string s;
  for (int i = 1; i <= agents; ++i) {
    s += "A" + std::to_string(i) + ".at = L" + std::to_string((i - 1) % locs + 1) + ";\n";
    s += "A" + std::to_string(i) + ".speed = " + std::to_string(i % 3 + 1) + ";\n";
  }
  for (int i = 1; i <= objs; ++i) {
    std::string l = "L" + std::to_string((i * 7) % locs + 1);
    s += "O" + std::to_string(i) + ".loc = " + l + ";\n" + l + ".items <<= O" + std::to_string(i) +
         ";\n";
  }
  return s;
}

// A random valid plan of up to `length` actions from the initial state: random ground actions,
// kept when applicable, up to 2000 draws a step; the plan ends at a step none of them fits. The
// actions named in `rare` (always applicable ones, such as a clock's tick) are kept only one
// draw in `rareOdds`, so that the others happen too.
inline Plan randomPlan(const Model& m, size_t length, std::mt19937& rng,
                       const std::set<std::string>& rare, int rareOdds) {
  Plan p;
  State s(m);
  Evaluator ev(m, s);
  std::vector<Value> frame;
  for (size_t step = 0; step < length; ++step) {
    bool applied = false;
    for (int attempt = 0; attempt < 2000 && !applied; ++attempt) {
      uint32_t id = std::uniform_int_distribution<uint32_t>(0, m.actions.size() - 1)(rng);
      const ActionSchema& a = m.actions[id];
      if (rare.count(a.name) && std::uniform_int_distribution<int>(0, rareOdds - 1)(rng) != 0)
        continue;
      PlanAction pa;
      pa.action = id;
      for (const ParamInfo& param : a.params) {
        const auto& members = m.types[param.type.entityType].members;
        pa.args.push_back(
            members[std::uniform_int_distribution<size_t>(0, members.size() - 1)(rng)]);
      }
      frame.assign(std::max<size_t>(a.frameSize, pa.args.size()), kNull);
      std::copy(pa.args.begin(), pa.args.end(), frame.begin());
      if (!ev.test(a.precondition, frame.data())) continue;
      pa.cost = ev.number(a.cost, frame.data(), 1);
      pa.duration = ev.number(a.duration, frame.data(), 1);
      ev.applyEffects(a.effectsBegin, a.effectsEnd, frame.data());
      p.cost += pa.cost;
      p.actions.push_back(std::move(pa));
      applied = true;
    }
    if (!applied) break;
  }
  return p;
}

inline std::shared_ptr<const Model> dwr() {
  return compile(readSource("examples/dwr/dwr.hatp"), readSource("examples/dwr/problem.hatp"));
}

}  // namespace hatp::test
