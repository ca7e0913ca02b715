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

class JsonText;

// `{"status", "cost", "actions", "tree", "stats"}`; `error` when the status is error. The
// write* functions produce the text (members into an object the caller opened); the trees are
// parsed from it.
void writeResultMembers(JsonText& out, const Model& model, const SearchResult& result);
void writePlanMembers(JsonText& out, const Model& model, const Plan& plan);
void writeStats(JsonText& out, const SearchStats& stats);
nlohmann::json resultToJson(const Model& model, const SearchResult& result);
nlohmann::json planToJson(const Model& model, const Plan& plan);
nlohmann::json statsToJson(const SearchStats& stats);

// "Take(K1, C1, P11)"
std::string actionText(const Model& model, const PlanAction& action);
// A numbered listing of the actions, the cost and the status.
std::string resultToText(const Model& model, const SearchResult& result);

}  // namespace hatp
