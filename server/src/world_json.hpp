#pragma once
// A session's world as JSON, both ways: attribute values and changes read from requests,
// states and divergences written to answers, plan actions read back from plan results.
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "hatp/model.hpp"
#include "hatp/search.hpp"
#include "hatp/state.hpp"

namespace hatp::server {

// Parses a JSON value for an attribute of the model. Returns false with a message.
bool parseAttrValue(const Model& m, ValueType type, const nlohmann::json& j, Value& out,
                    std::string& why);
// Every entity with its type ("@type") and attribute values.
nlohmann::json stateJson(const Model& m, const State& s);
// Where `belief` differs from `world`; unknown beliefs have "known": false.
nlohmann::json divergences(const Model& m, const State& world, const State& belief);
// Applies {"entity", "attribute", "value"|"add"|"remove"} to `state`; "" or why not.
std::string applyChange(const Model& m, State& state, const nlohmann::json& c);
// The action of a plan result (`{"name", "args"}`): its schema and frame. False when the
// model has no such action.
bool planActionFrame(const Model& m, const nlohmann::json& a, uint32_t& id,
                     std::vector<Value>& frame);
// The plan from its first action not `done` on (nullopt when an action is not the model's);
// `firstIndex` gets the plan index of its first action.
std::optional<Plan> remainingPlan(const Model& m, const nlohmann::json& actions,
                                  const std::vector<bool>& done, size_t& firstIndex);

}  // namespace hatp::server
