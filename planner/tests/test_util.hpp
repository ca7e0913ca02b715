#pragma once
// Helpers for planner tests: compile text, plan, read results.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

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

inline std::shared_ptr<const Model> dwr() {
  return compile(readSource("examples/dwr/dwr.hatp"), readSource("examples/dwr/problem.hatp"));
}

}  // namespace hatp::test
