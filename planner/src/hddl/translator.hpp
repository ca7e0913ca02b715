#pragma once
// The HDDL translator (translator.cpp): from the s-expressions of a domain and a problem to the
// HATP syntax tree, with the transformations that `options` turn on.
#include "hatp/diagnostics.hpp"
#include "hatp/hddl.hpp"
#include "hddl/sexpr.hpp"

namespace hatp::hddl {

// Reads both files (errors to `sink`; throws DiagnosticError when reading found any), then
// translates them into `out` (errors to `sink`, for the caller to throw).
void translate(const SExprs& domain, const SExprs& problem, const HddlOptions& options,
               HddlTranslation& out, DiagnosticSink& sink);

}  // namespace hatp::hddl
