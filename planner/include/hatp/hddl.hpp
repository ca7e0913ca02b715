#pragma once
// HDDL (Höller et al., AAAI 2020, with the IPC 2020 total-order addendum) as input, and the
// IPC 2020 plan format as output.
//
// An HDDL domain and problem are translated into the HATP syntax tree (ast::Program) and
// compiled by the ordinary compiler, so the one search serves both languages:
// - types become entity types (`object` is an ordinary type; a type without a parent derives
//   from `object`); constants and objects become entities, named exactly as written;
// - a predicate of arity 0 is a bool atom of the synthetic entity `__world` (type `__World`),
//   of arity 1 a bool atom of its first argument's type, of arity 2 a set of the second
//   argument's type on the first's, of arity k >= 3 a set of integers on the first argument's
//   type whose elements pack the other arguments (`__pack(x2, ..., xk)`, mixed radix over the
//   entity count); predicates no action changes are static;
// - actions keep their preconditions; effects apply deletes first, then adds (add wins);
// - every HDDL method is one decomposition of the HATP method named after its task, named after
//   the HDDL method; parameters outside the task head become SELECT bindings in declaration
//   order, each carrying the precondition conjuncts whose variables are bound at that point;
// - the problem's `:htn` is the goal (a hidden `__top` task when it has parameters or
//   constraints), and a state `:goal` is checked by a final hidden action `__goal`.
// Names starting with `__` are reserved and never appear in IPC output.
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "hatp/ast.hpp"
#include "hatp/diagnostics.hpp"
#include "hatp/functions.hpp"
#include "hatp/model.hpp"
#include "hatp/search.hpp"

namespace hatp {

struct HddlInput {
  std::string domainName = "domain.hddl";
  std::string domainText;
  std::string problemName = "problem.hddl";
  std::string problemText;
};

struct HddlOptions {
  // The total-order fragment (the default) rejects methods and initial task networks whose
  // subtasks are not totally ordered; when true, they are kept as HATP partial orders.
  bool allowPartialOrder = false;
  // Compile-time method transformations (docs/planner.md, "Search techniques"); each keeps the
  // plans valid and can be turned off to measure it (`hatp plan --hddl ... --transform LIST`,
  // `hatp_ipc_bench --transform LIST`; setHddlTransforms below).
  // - pullup: a method also checks the preconditions of its leading actions (those no earlier
  //   subtask can change; conjuncts over static predicates and equalities of any action of the
  //   body), so that its free variables are bound against the state when the method is tried;
  bool pullup = true;
  // - orderBindings: a free variable that a conjunct `(p ?bound ?x)` generates (candidates from
  //   a set) is bound before the variables declared ahead of it that it does not depend on.
  bool orderBindings = true;
  // - reverseIndex: a binary predicate p with a conjunct `(p ?x A)` (A bound) in a SELECT of ?x
  //   gets a hidden set attribute `__inv_p` on the second argument's type holding the first
  //   arguments, kept in step by :init and mirror effects; the conjunct reads `?x >> A.__inv_p`,
  //   so the indexed bindings take ?x's candidates from A's set (or from the set of a
  //   `(q B ?x)` of the same SELECT when that one is smaller) instead of scanning ?x's type.
  bool reverseIndex = true;
};

// Sets the transformations from a comma list, as the CLI's and the benchmark's `--transform`
// take it: `all` (the default), `none` (or `off`), transformation names (`pullup`,
// `order-bindings`, `reverse-index`: only those on) and `no-NAME` (all but that one), applied
// in order. Returns "" or, leaving `options` as they were, an error naming the unknown item.
std::string setHddlTransforms(HddlOptions& options, std::string_view list);

// The transformations on, as setHddlTransforms reads them back: `all`, `none` or a list.
std::string hddlTransformsText(const HddlOptions& options);

// What each compile-time transformation did (all zero when it is off; HddlOptions).
struct HddlPullupStats {
  uint32_t methods = 0;          // methods (and the hidden `__top`) given pulled-up literals
  uint32_t literals = 0;         // literals pulled up, over all of them
  uint32_t entryConditions = 0;  // entry conditions, over all compound tasks
  uint32_t rounds = 0;           // rounds of the entry-condition fixpoint
};
struct HddlBindingOrderStats {
  uint32_t moved = 0;  // variables bound before a variable declared ahead of them
};
struct HddlReverseIndexStats {
  uint32_t predicates = 0;     // predicates given a reverse index `__inv_p`
  uint32_t conjuncts = 0;      // binding conjuncts read through one
  uint32_t mirrorEffects = 0;  // action effects added to keep the indexes in step
  uint32_t mirrorFacts = 0;    // :init facts added
};
struct HddlTransformStats {
  HddlPullupStats pullup;
  HddlBindingOrderStats bindingOrder;
  HddlReverseIndexStats reverseIndex;
};

// A goal task as names: the task (or action) and its arguments' entity names.
struct HddlGoalTask {
  std::string name;
  std::vector<std::string> args;
  SourceLoc loc;
};

// The HATP syntax tree an HDDL domain and problem translate to.
struct HddlTranslation {
  ast::Program program;
  SourceSet sources;  // 0: domain, 1: problem
  std::vector<HddlGoalTask> goal;
  std::string domainName, problemName;  // as declared in `(define (domain ...))`
  std::vector<Diagnostic> warnings;
  HddlTransformStats stats;
};

// Parses both files and translates them. Throws DiagnosticError with every error found, each
// `file:line:column: error: message`; features outside the supported fragment are named.
HddlTranslation translateHddl(const HddlInput& input, const HddlOptions& options = {});

struct HddlProblem {
  std::shared_ptr<const Model> model;
  Goal goal;
  std::string domainName, problemName;
  std::vector<Diagnostic> warnings;  // the translator's and the compiler's
  HddlTransformStats stats;
};

// translateHddl, then compileProgram with `registry` plus the built-in `__pack`.
HddlProblem compileHddl(const HddlInput& input,
                        const FunctionRegistry& registry = FunctionRegistry(),
                        const HddlOptions& options = {});

// The search settings for HDDL problems (docs/planner.md, "Search techniques"): the first plan,
// repeated-ancestor pruning and a failure cache of up to 4M entries (32 MB), besides the
// defaults (loop check, indexed bindings). The caller's limits are kept.
void applyHddlSearchDefaults(SearchOptions& options);

// Reserved names (`__world`, `__goal`, `__top`...): hidden in IPC output.
inline bool isHiddenName(std::string_view name) {
  return name.size() >= 2 && name.substr(0, 2) == "__";
}

// The IPC 2020 plan format: `==>`, one line per primitive action `id name args`, `root ids`,
// one line per decomposition `id task args -> method child-ids`, `<==`. Ids are shared between
// actions and tree nodes; hidden actions and tasks are left out (a hidden task's children take
// its place). Methods without a name (HATP domains) are written `task_decomposition-number`.
std::string planToIpc(const Model& model, const Plan& plan);

}  // namespace hatp
