#pragma once
// Reading plans in the IPC 2020 format (`hatp plan --format ipc`, or any HTN planner's) and
// checking them with the project's verifier (verify.hpp), independently of the search.
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "hatp/model.hpp"
#include "hatp/verify.hpp"

namespace hatp {

// The IPC plan as the tree JSON verifyPlan reads (`actions`, `tree.roots`, `tree.nodes`), with
// the hidden parts of the translation put back (a state goal's `__goal` action, the `__top`
// task of a parameterised initial network). Method variables are left to be inferred. Throws
// std::invalid_argument naming the line for text that is not an IPC plan of this model.
nlohmann::json ipcPlanToJson(const Model& model, const Goal& goal, std::string_view text);

// Parses and verifies; a parse error is reported as the violation ("line N: ...").
VerifyResult verifyIpcPlan(const Model& model, const Goal& goal, std::string_view text);

}  // namespace hatp
