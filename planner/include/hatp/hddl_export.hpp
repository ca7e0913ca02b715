#pragma once
// An HATP domain and problem written as HDDL (the IPC 2020 total-order dialect that
// hatp/hddl.hpp reads, with PDDL action costs). docs/hddl-export.md describes the mapping:
// - entity types become types (under `object`), entities objects; `null` is a constant that
//   stands for NULL, strings and integers are constants of the types `hatp_string`, `hatp_int`;
// - an atom attribute `E.a` is a binary predicate `(a ?e ?v)` true for exactly one value (null
//   included); a bool atom a unary predicate; a set `E.s` the pairs `(s ?e ?v)`;
// - an action keeps its name; IF effects split it into variants (one action per combination
//   of branches) and attribute paths in its effects become extra parameters: such an action is
//   called through a compound task `do_NAME` whose methods bind them when it runs;
// - each decomposition becomes one method per linearisation of its subtasks, SELECT variables
//   become method parameters constrained by the binding's condition (SELECTONCE: the first one
//   in declaration order), the goal block a method without subtasks;
// - costs become `(increase (total-cost) N)` when they are constants.
// Constructs that have no faithful HDDL form are reported, never approximated.
#include <string>
#include <vector>

#include "hatp/diagnostics.hpp"
#include "hatp/model.hpp"

namespace hatp {

struct HddlExportOptions {
  std::string domainName = "hatp-domain";
  std::string problemName = "hatp-problem";
};

struct HddlExport {
  std::string domain, problem;  // the two HDDL texts
};

// Writes the model's domain and its initial state with `goal` as the problem. Throws
// DiagnosticError listing every construct that cannot be exported (file:line:column).
HddlExport exportHddl(const Model& model, const Goal& goal, const HddlExportOptions& options = {});

}  // namespace hatp
