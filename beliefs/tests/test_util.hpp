#pragma once
#include <gtest/gtest.h>

#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "hatp/beliefs/extension.hpp"
#include "hatp/plan_io.hpp"
#include "hatp/planning.hpp"

namespace hatp::beliefs::test {

inline std::string readFile(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << "cannot read " << path;
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline std::string example(const std::string& name) {
  return std::string(HATP_SOURCE_DIR) + "/examples/beliefs/" + name;
}

struct Loaded {
  std::shared_ptr<const Model> model;
  std::shared_ptr<const BeliefModel> beliefs;
};

// The model and its belief model.
inline Loaded compiled(const ModelInput& input) {
  FunctionRegistry registry;
  Loaded l;
  l.model = compileModel(input, registry);
  l.beliefs = compileBeliefModel(*l.model);
  return l;
}

// The domain file, then state files, then `name=value` function bindings.
inline Loaded load(const std::string& domainPath, const std::vector<std::string>& states = {},
                   const std::vector<std::string>& functions = {}) {
  ModelInput input;
  input.domainName = domainPath;
  input.domainText = readFile(domainPath);
  for (const auto& s : states) input.states.push_back({s, readFile(s)});
  input.functionBindings = functions;
  return compiled(input);
}

inline Loaded loadText(const std::string& text) {
  ModelInput input;
  input.domainName = "test.hatp";
  input.domainText = text;
  return compiled(input);
}

struct PlanRun {
  PlanningOutcome outcome;
  std::vector<std::string> actions;  // "Name(A, B)"
  nlohmann::json json;
};

// Plans the goal in mode optimal, with belief tracking or without.
inline PlanRun plan(const Loaded& l, const std::string& goalText, bool beliefAware,
                    std::map<EntityId, const State*> given = {}) {
  Goal goal = compileGoal(*l.model, goalText);
  State state(*l.model);
  BeliefExtension ext(l.beliefs, std::move(given));
  PlanningRequest request;
  request.search.mode = SearchMode::Optimal;
  if (beliefAware) request.extensions.push_back(&ext);
  PlanRun r;
  r.outcome = planForTeam(*l.model, state, goal, std::move(request));
  r.json = r.outcome.json;
  if (r.outcome.result.plan)
    for (const PlanAction& a : r.outcome.result.plan->actions)
      r.actions.push_back(actionText(*l.model, a));
  return r;
}

// The divergences of `agent` after action `step` (-1: initially), as "Entity.attr".
inline std::vector<std::string> divergent(const nlohmann::json& out, const std::string& agent,
                                          int step) {
  std::vector<std::string> facts;
  const auto& steps = out.at("beliefs").at("steps");
  const auto& s = steps.at(static_cast<size_t>(step + 1));
  for (const auto& d : s.at("divergences").at(agent))
    facts.push_back(d.at("entity").get<std::string>() + "." + d.at("attribute").get<std::string>());
  return facts;
}

}  // namespace hatp::beliefs::test
