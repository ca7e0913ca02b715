#pragma once
// Replays a plan (the JSON of `hatp plan --json`) with code independent of the search.
#include <nlohmann/json.hpp>
#include <string>

#include "hatp/model.hpp"
#include "hatp/state.hpp"

namespace hatp {

struct VerifyResult {
  bool valid = false;
  std::string violation;  // the first violation found
  size_t actions = 0;     // actions replayed
  double cost = 0;        // their total cost
};

struct VerifyOptions {
  // Plans that name methods but not their variables (the IPC format): a binding the tree does
  // not give is read from the children's arguments when a subtask passes it on, otherwise it
  // is the first candidates (in type order) that satisfy the bindings' conditions.
  bool inferBindings = false;
};

// Checks that the decomposition tree refines `goal` from `initial`: each method choice,
// binding and subtask order is allowed, and every action's preconditions hold when it runs.
VerifyResult verifyPlan(const Model& model, const State& initial, const Goal& goal,
                        const nlohmann::json& plan, const VerifyOptions& options = {});

}  // namespace hatp
