// The HDDL reader: parse and translate a domain and a problem, compile them, plan with a small
// node limit, and write the plan in the IPC format. Input: domain text, a line "%%", problem
// text (seeds: bench/ipc, planner/tests/hddl). Refusals are DiagnosticError with positions.
#include <cstdint>

#include "harness.hpp"
#include "hatp/diagnostics.hpp"
#include "hatp/hddl.hpp"
#include "hatp/hddl_verify.hpp"
#include "hatp/search.hpp"
#include "hatp/state.hpp"

using hatp::fuzz::finding;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::vector<std::string> parts = hatp::fuzz::splitParts(hatp::fuzz::text(data, size), 2);
  hatp::HddlInput input;
  input.domainText = parts[0];
  if (parts.size() > 1) input.problemText = parts[1];
  hatp::HddlProblem problem;
  try {
    problem = hatp::compileHddl(input);
  } catch (const hatp::DiagnosticError& e) {
    if (e.diagnostics().empty()) finding("DiagnosticError without a diagnostic");
    for (const auto& d : e.diagnostics())
      if (d.file.empty() || d.message.empty()) finding("diagnostic without a place: " + d.format());
    return 0;
  }
  hatp::SearchOptions options;
  hatp::applyHddlSearchDefaults(options);
  options.nodeLimit = 200;
  options.failureCacheEntries = 1 << 12;
  hatp::State state(*problem.model);
  hatp::SearchResult result = hatp::search(*problem.model, state, problem.goal, options);
  if (result.status == hatp::PlanStatus::Error && result.error.empty())
    finding("search error without a message");
  if (result.plan) {
    // The IPC text of a plan found must verify (hddl_verify.cpp reads it back independently).
    std::string ipc = hatp::planToIpc(*problem.model, *result.plan);
    hatp::VerifyResult v = hatp::verifyIpcPlan(*problem.model, problem.goal, ipc);
    if (!v.valid) finding("the IPC plan does not verify: " + v.violation + "\n" + ipc);
  }
  return 0;
}
