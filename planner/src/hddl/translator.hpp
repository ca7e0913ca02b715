#pragma once
// The HDDL translator: reads the domain and the problem into the intermediate form (ir.hpp)
// and translates them into the HATP syntax tree, running the transformations (pullup.cpp,
// binding_order.cpp, reverse_index.cpp) as passes. `translate` is its entry point; the class is
// defined over translator.cpp (reading, declarations), formulas.cpp (terms, formulas, effects,
// actions) and methods.cpp (task networks, bindings, methods, the problem).
#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "hatp/ast.hpp"
#include "hatp/diagnostics.hpp"
#include "hatp/hddl.hpp"
#include "hddl/binding_order.hpp"
#include "hddl/ir.hpp"
#include "hddl/pullup.hpp"
#include "hddl/reverse_index.hpp"
#include "hddl/sexpr.hpp"

namespace hatp::hddl {

// Reads both files (errors to `sink`; throws DiagnosticError when reading found any), then
// translates them into `out` (errors to `sink`, for the caller to throw).
void translate(const SExprs& domain, const SExprs& problem, const HddlOptions& options,
               HddlTranslation& out, DiagnosticSink& sink);

// What one action's effects read in `when` conditions and write.
struct EffectContext {
  std::set<std::string> conditionReads, written;
  std::vector<WritePattern> writes;
  SourceLoc conditionLoc;
  int64_t cost = 0;  // the sum of `(increase (total-cost) N)` (action costs)
};

class Translator {
 public:
  Translator(HddlTranslation& out, DiagnosticSink& sink, const HddlOptions& options)
      : out_(out), sink_(sink), opt_(options), pullup_(decl_), order_(decl_), index_(decl_) {}

  void readDomain(const SExprs& s);
  void readProblem(const SExprs& s);
  void build(const SExprs& dom, const SExprs& prob);

 private:
  void unsupported(const SExprs& s, uint32_t n, const std::string& what);
  void setOnce(const SExprs& s, uint32_t sec, uint32_t& slot, const char* what);
  bool reserved(const SExprs& s, uint32_t n, std::string_view name);

  // (define (KIND NAME) ...)
  bool defineForm(const SExprs& s, const char* kind, uint32_t& root, std::string& name);
  void requirements(const SExprs& s, uint32_t sec);

  // Action costs (PDDL 3.1 :action-costs): `(:functions (total-cost) - number)` only. With it,
  // an action costs the sum of its `(increase (total-cost) N)` effects (0 without one).
  void functionsSection(const SExprs& s, uint32_t sec);
  void metricSection(const SExprs& s, uint32_t sec);

  // `a b - t c ?x - u`: names with their types ("" when none is given), from child `start`.
  std::vector<TypedName> typedList(const SExprs& s, uint32_t list, uint32_t start, bool variables);
  TypeRec* declareType(const std::string& name, SourceLoc loc);
  void typesSection(const SExprs& s, uint32_t sec);
  void entitiesSection(const SExprs& s, uint32_t sec, const char* what);
  void predicatesSection(const SExprs& s, uint32_t sec);

  // Reads `:key value` pairs from child `start` on.
  std::vector<std::pair<std::string, uint32_t>> fields(const SExprs& s, uint32_t n, uint32_t start,
                                                       const char* what);
  bool nameOf(const SExprs& s, uint32_t n, const char* what, std::string& name);
  void taskSection(const SExprs& s, uint32_t sec);
  void actionSignature(const SExprs& s, uint32_t sec);

  // Types without a parent derive from `object` (unless `object` derives from them); every
  // type gets an internal name that collides with no entity and no built-in type.
  void finishTypes();

  // The internal name of a type used in the domain or problem ("" and an error if unknown).
  std::string typeRef(const std::string& name, SourceLoc loc);
  Scope scopeOf(const std::vector<TypedName>& params);

  // A variable's name under the renaming of a pulled-up condition (itself without one).
  std::string_view renamed(std::string_view a) const;
  ast::ExprPtr term(const SExprs& s, uint32_t n, const Scope& scope);

  // The static type of a term (HDDL name), "" if unknown.
  std::string termType(const SExprs& s, uint32_t n, const Scope& scope) const;
  const PredRec* predicate(const SExprs& s, uint32_t n);

  // Checks that an argument's static type fits a parameter's (an error otherwise: the HATP
  // compiler types every expression).
  void checkArgType(const SExprs& s, uint32_t arg, const Scope& scope, const std::string& expected,
                    const std::string& what);
  ast::ExprPtr packCall(const SExprs& s, uint32_t n, const Scope& scope);
  void checkAtomArgs(const SExprs& s, uint32_t n, const PredRec& p, const Scope& scope);

  // A predicate atom as a condition.
  ast::ExprPtr atomCondition(const SExprs& s, uint32_t n, const Scope& scope);

  // Variables of a quantifier's list, with their types.
  std::vector<TypedName> quantified(const SExprs& s, uint32_t n);
  ast::ExprPtr formula(const SExprs& s, uint32_t n, Scope& scope, uint32_t depth);

  // Predicates a formula reads.
  void predicatesRead(const SExprs& s, uint32_t n, std::set<std::string>& out,
                      uint32_t depth = 0) const;
  ast::Effect atomEffect(const SExprs& s, uint32_t n, const Scope& scope, bool remove,
                         EffectContext& ctx);
  void effect(const SExprs& s, uint32_t n, Scope& scope, ast::EffectList& dels,
              ast::EffectList& adds, EffectContext& ctx, uint32_t depth);
  void action(const SExprs& s, uint32_t n);

  // Subtasks and their order, as HATP task calls. Returns false when they are not totally
  // ordered (only possible when partial order is allowed).
  // Any length: the compiler runs a body of more than 64 subtasks in sequence.
  bool taskNetwork(const SExprs& s, uint32_t subs, uint32_t ordering, bool ordered,
                   const Scope& scope, std::vector<ast::TaskCall>& out, const std::string& where,
                   SourceLoc whereLoc);
  ast::ExprPtr translate(const Cond& c, Scope& scope);

  // `(p ?x A)` as `?x >> A.__inv_p`; p gets its reverse index.
  ast::ExprPtr translateInverse(const Cond& c, Scope& scope);

  // Binds `vars` with SELECTs whose conditions hold the conjuncts bound at that point;
  // conjuncts over the already bound variables go to `pre`.
  void bindings(const std::vector<Cond>& conds, const std::vector<Var>& declared,
                const std::set<std::string>& used, Scope& scope, ast::Block& pre,
                std::vector<ast::Binding>& out, SourceLoc loc);

  // Variables the subtasks of a network mention.
  void subtaskVars(const SExprs& s, uint32_t subs, std::set<std::string>& out) const;
  void method(const SExprs& s, uint32_t n);

  // The methods' conditions (with the pullup), bindings and declarations, in file order.
  void finishMethods();

  // A method that never applies, with the task's own parameter types.
  ast::MethodDecl placeholder(const Signature& sig);

  // An abstract task without methods cannot be achieved: it gets a placeholder. So does, as its
  // first method, a task one of whose methods narrows a parameter's type (the method applies
  // only to arguments of the narrower type, which the search checks): the HATP compiler then
  // checks call sites against no single method's types, and the verifier reads arguments with
  // the task's types.
  void placeholderMethods();

  // The HDDL name of an internal type name.
  std::string hddlType(const std::string& internal) const;
  void htn(const SExprs& s, uint32_t n);
  int64_t entityId(std::string_view name) const;
  void init(const SExprs& s, uint32_t n);
  void stateGoal(const SExprs& s, uint32_t n);
  void emitDeclarations();

  HddlTranslation& out_;
  DiagnosticSink& sink_;
  const HddlOptions& opt_;
  Declarations decl_;
  Pullup pullup_;
  BindingOrder order_;
  ReverseIndex index_;
  // The renaming of the pulled-up condition being translated (null: none).
  const std::unordered_map<std::string, std::string>* rename_ = nullptr;
  std::vector<PendingMethod> pending_;
  std::vector<uint32_t> actions_, methods_;
  std::set<std::string> methodTasks_;
  // Where each method name was declared: IPC plans name methods, so a name is one method.
  std::map<std::string, SourceLoc> methodNames_;
  std::set<std::string> unknownTypes_;  // reported once each
  bool totalCost_ = false;              // (:functions (total-cost)): action costs
  uint32_t htn_ = kNone, init_ = kNone, goal_ = kNone;
};

}  // namespace hatp::hddl
