#pragma once
// Plans as JSON (the `hatp plan --json` object) and as a readable listing.
#include <nlohmann/json.hpp>
#include <string>

#include "hatp/search.hpp"

namespace hatp {

// A value as JSON: entity names and strings as strings, numbers, booleans, null.
nlohmann::json valueToJson(const Model& model, ValueType type, Value v);

// Names of the agents of an action step: the Agent-typed arguments, the actor first.
std::vector<std::string> actionAgents(const Model& model, const PlanAction& action);

// `{"status", "cost", "actions", "tree", "stats"}`; `error` when the status is error.
nlohmann::json resultToJson(const Model& model, const SearchResult& result);
nlohmann::json planToJson(const Model& model, const Plan& plan);
nlohmann::json statsToJson(const SearchStats& stats);

// "Take(K1, C1, P11)"
std::string actionText(const Model& model, const PlanAction& action);
// A numbered listing of the actions, the cost and the status.
std::string resultToText(const Model& model, const SearchResult& result);

}  // namespace hatp
