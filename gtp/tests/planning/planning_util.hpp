#pragma once
// Helpers for the tests that plan through the real HATP search with the GTP's predicates.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "hatp/gtp/planner_adapter.hpp"
#include "hatp/gtp/scene.hpp"
#include "hatp/model.hpp"
#include "hatp/plan_io.hpp"
#include "hatp/search.hpp"

namespace hatp::gtp::test {

inline std::string source(const std::string& relative) {
  std::ifstream in(std::filesystem::path(HATP_SOURCE_DIR) / relative, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Geo {
  std::shared_ptr<GeometricWorld> world;
  std::unique_ptr<PlannerAdapter> adapter;
  std::shared_ptr<const Model> model;
};

inline Geo load(const std::string& domain, const std::string& state, const SceneDesc& scene,
                AdapterOptions options = {}) {
  Geo g;
  g.world = std::make_shared<GeometricWorld>(scene);
  g.adapter = std::make_unique<PlannerAdapter>(g.world, options);
  FunctionRegistry registry;
  g.adapter->registerFunctions(registry);
  ModelInput in;
  in.domainName = "domain.hatp";
  in.domainText = domain;
  if (!state.empty()) in.states.push_back({"state.hatp", state});
  g.model = compileModel(in, registry);
  return g;
}

inline SceneDesc sceneFile(const std::string& relative) {
  return loadSceneFile(std::filesystem::path(HATP_SOURCE_DIR) / relative);
}

inline SceneDesc sceneJson(const nlohmann::json& j, const std::string& relativeDir) {
  SceneLoadOptions o;
  o.baseDir = std::filesystem::path(HATP_SOURCE_DIR) / relativeDir;
  return parseScene(j, o);
}

inline SearchResult plan(Geo& g, const std::string& goal, SearchMode mode = SearchMode::First) {
  State state(*g.model);
  SearchOptions o;
  o.mode = mode;
  o.timeLimit = std::chrono::milliseconds(60000);
  SearchResult r = planWithGeometry(*g.model, state, compileGoal(*g.model, goal), o, *g.adapter);
  if (!r.plan && r.error.empty()) r.error = g.adapter->lastFailure();
  return r;
}

inline std::string actions(const Model& model, const SearchResult& r) {
  if (!r.plan) return std::string("<no plan: ") + statusName(r.status) + " " + r.error + ">";
  std::string s;
  for (const auto& a : r.plan->actions) s += (s.empty() ? "" : " ") + actionText(model, a);
  return s;
}

}  // namespace hatp::gtp::test
