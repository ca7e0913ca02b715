// The HATP reader as a user meets it: parse, type-check and compile a domain and a state,
// resolve a goal, then plan with a small node limit. Input: domain text, optionally followed
// by a line "%%" and a state text, and another "%%" and a goal text (seeds: examples/).
// Expected refusals are DiagnosticError with positions; anything else that escapes, a
// diagnostic without a place, a search error without a message, or a plan that the verifier
// (independent of the search) refuses is a finding.
#include <cstdint>
#include <memory>

#include "harness.hpp"
#include "hatp/diagnostics.hpp"
#include "hatp/functions.hpp"
#include "hatp/model.hpp"
#include "hatp/planning.hpp"
#include "hatp/state.hpp"
#include "hatp/verify.hpp"

namespace {

using hatp::fuzz::finding;

// Every error must name a place in a file the reader was given (the goal text is "<goal>").
void checkPlaced(const hatp::DiagnosticError& e) {
  if (e.diagnostics().empty()) finding("DiagnosticError without a diagnostic");
  for (const auto& d : e.diagnostics())
    if (d.severity == hatp::Severity::Error && (d.file.empty() || d.message.empty()))
      finding("diagnostic without a place or a message: " + d.format());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::vector<std::string> parts = hatp::fuzz::splitParts(hatp::fuzz::text(data, size), 3);
  hatp::ModelInput input;
  input.domainText = parts[0];
  if (parts.size() > 1) input.states.push_back({"state.hatp", parts[1]});
  hatp::FunctionRegistry registry;
  std::shared_ptr<const hatp::Model> model;
  try {
    model = hatp::compileModel(input, registry);
  } catch (const hatp::DiagnosticError& e) {
    checkPlaced(e);
    return 0;
  }
  if (parts.size() < 3) return 0;
  hatp::Goal goal;
  try {
    goal = hatp::compileGoal(*model, parts[2]);
  } catch (const hatp::DiagnosticError& e) {
    checkPlaced(e);
    return 0;
  }
  hatp::State state(*model);
  hatp::PlanningRequest request;
  // Small: a fuzz input is run thousands of times a second; the engine's paths (bindings,
  // backtracking, costs, social rules, team view) are reached within a few dozen nodes.
  request.search.nodeLimit = 200;
  hatp::PlanningOutcome run = hatp::planForTeam(*model, state, goal, std::move(request));
  if (run.result.status == hatp::PlanStatus::Error && run.result.error.empty())
    finding("search error without a message");
  // A plan found must replay: the verifier shares no code with the search.
  if (run.result.plan) {
    hatp::State initial(*model);
    hatp::VerifyResult v = hatp::verifyPlan(*model, initial, goal, run.json);
    if (!v.valid) finding("the plan found does not verify: " + v.violation);
  }
  return 0;
}
