#pragma once
// The compiled domain and problem: an immutable Model shared by any number of searches.
// Names are resolved to dense ids; expressions and effects are flat node arrays.
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "hatp/ast.hpp"
#include "hatp/diagnostics.hpp"
#include "hatp/functions.hpp"
#include "hatp/value.hpp"

namespace hatp {

struct EntityTypeInfo {
  std::string name;
  TypeId parent = kNone;
  bool isAgent = false;           // Agent or derived from it
  std::vector<EntityId> members;  // all instances, subtypes included, in declaration order
  SourceLoc loc;
};

struct AttributeInfo {
  std::string name;
  TypeId owner = kNone;
  ValueType valueType;
  bool isStatic = false;
  bool isSet = false;
  // Kept in step with other attributes by the effects that write those (the HDDL reverse index
  // `__inv_p`): its writes are no data cause of their own, so plan analyses leave it out.
  bool derived = false;
  uint32_t storage = 0;  // index among atoms or among sets
  SourceLoc loc;
};

struct EntityInfo {
  std::string name;
  TypeId type = kNone;
  SourceLoc loc;
};

enum class Op : uint8_t {
  Const,    // imm
  Var,      // slot a
  AtomGet,  // object a, attribute imm
  SetHas,   // element a, object b, attribute imm
  SetSize,  // object a, attribute imm
  Eq,
  Ne,
  Lt,
  Le,
  Gt,
  Ge,  // a, b
  Add,
  Sub,
  Mul,
  Div,
  Mod,     // a, b
  Neg,     // a
  And,     // children lists[a .. a+b)
  Or,      // children lists[a .. a+b)
  Not,     // a
  Exist,   // slot a, type imm, body b
  Forall,  // slot a, type imm, filter b, body c
  Call,    // function imm, arguments lists[a .. a+b)
};

struct ExprNode {
  Op op = Op::Const;
  ValueType type;
  uint32_t a = 0, b = 0, c = 0;
  int64_t imm = 0;
  SourceLoc loc;
};

enum class EffOp : uint8_t { Assign, Add, Remove, If, Forall, Call };

struct EffectNode {
  EffOp op = EffOp::Assign;
  AttrId attr = kNone;
  uint32_t object = kNone, value = kNone;  // expressions
  uint32_t condition = kNone;              // If test / Forall filter
  uint32_t thenBegin = 0, thenEnd = 0;     // ranges in Model::effectLists
  uint32_t elseBegin = 0, elseEnd = 0;
  uint32_t slot = 0;    // Forall variable
  TypeId type = kNone;  // Forall type
  SourceLoc loc;
};

struct ParamInfo {
  std::string name;
  ValueType type;
};

struct ActionSchema {
  std::string name;
  std::vector<ParamInfo> params;
  std::vector<uint32_t> agentParams;  // Agent-typed parameters; the first is the actor
  uint32_t frameSize = 0;
  uint32_t precondition = kNone;  // expression (And), kNone: true
  uint32_t effectsBegin = 0, effectsEnd = 0;
  uint32_t cost = kNone;                      // expression, kNone: 1
  uint32_t duration = kNone;                  // expression, kNone: 1
  bool callsPredicates = false;               // preconditions call external functions
  std::vector<AttrId> readAttrs, writeAttrs;  // statically, which attributes it may touch
  SourceLoc loc;
};

enum class BindKind : uint8_t { Select, SelectOnce, SelectOrdered };

struct BindingSpec {
  BindKind kind = BindKind::Select;
  std::string var;
  uint32_t slot = 0;
  TypeId type = kNone;
  uint32_t condition = kNone;  // kNone: any entity of the type
  uint32_t relation = kNone;   // SelectOrdered key
  bool descending = false;
  SourceLoc loc;
};

struct TaskRef {
  bool primitive = false;
  uint32_t id = 0;                        // action id, or compound task id
  uint32_t argsBegin = 0, argsCount = 0;  // expressions in Model::lists
  uint64_t predecessors = 0;              // bit i: subtask i must come first
  std::string label;
  SourceLoc loc;
};

struct DecompositionSchema {
  std::string name;  // ast::Decomposition::name (the HDDL method name), may be empty
  uint32_t precondition = kNone;
  std::vector<BindingSpec> bindings;
  std::vector<TaskRef> tasks;
  uint64_t allTasks = 0;  // mask of all subtasks (sequential: their number)
  bool totallyOrdered = true;
  // More than 64 subtasks (a total order): they are stored in execution order, predecessors
  // are 0 and a body's progress is the count of subtasks started, not a mask.
  bool sequential = false;
  SourceLoc loc;
};

struct MethodSchema {
  std::string name;
  std::vector<ParamInfo> params;
  uint32_t frameSize = 0;
  std::vector<std::string> slotNames;  // params, then bindings, then quantified variables
  std::vector<ValueType> slotTypes;
  uint32_t goal = kNone;  // kNone: no goal condition
  std::vector<DecompositionSchema> decompositions;
  SourceLoc loc;
};

struct CompoundTask {
  std::string name;
  uint32_t arity = 0;
  std::vector<uint32_t> methods;  // in file order
};

struct FunctionInfo {
  std::string name;
  std::shared_ptr<const ExternalFunction> external;  // set for C++ functions
  // In-language definitions:
  std::vector<ParamInfo> params;
  bool anyArity = false;
  uint32_t body = kNone;
  uint32_t frameSize = 0;
  BaseKind resultKind = BaseKind::Number;
  SourceLoc loc;
};

// ------------------------------------------------------------------ social rules
// The compiled `socialRules` blocks (docs/language.md, "Social rules"). SocialRulesJudge
// (social_rules.hpp) applies them to plans.

// Which agents a rule is about: the union of its parts.
struct AgentSelector {
  bool all = false;     // `all`: every agent
  bool humans = false;  // `humans`: the agents of Model::humans
  std::vector<TypeId> types;
  std::vector<EntityId> entities;
  bool empty() const { return !all && !humans && types.empty() && entities.empty(); }
};

enum class SocialRuleKind : uint8_t {
  WastedTime,
  EffortBalance,
  Intricacy,
  UndesirableSequence,
  UndesirableState
};

enum class TimeMeasure : uint8_t {
  Waiting,     // time between two of its actions spent waiting for another agent's action
  Idle,        // time between its first start and last end when it does nothing
  Unoccupied,  // makespan - busy time
};

struct PatternVar {
  std::string name;
  TypeId type = kNone;  // kNone: any value
};

struct PatternArgSpec {
  enum Kind : uint8_t { Any, Var, Const };
  Kind kind = Any;
  uint32_t var = 0;     // Var: index in SocialRule::vars
  Value value = kNull;  // Const
};

struct PatternStepSpec {
  uint32_t action = 0;
  std::vector<PatternArgSpec> args;
  SourceLoc loc;
};

struct SocialRule {
  std::string name;
  SocialRuleKind kind = SocialRuleKind::UndesirableSequence;
  bool hard = true;
  double weight = 0;    // soft rules: the penalty per violation
  bool enabled = true;  // `off;` declares it disabled (a request may enable it)
  SourceLoc loc;

  // WastedTime, EffortBalance: the agents judged (default: all).
  AgentSelector agents;
  // WastedTime: which time, and whether the bound applies to each agent or to their sum.
  TimeMeasure measure = TimeMeasure::Waiting;
  bool total = false;
  // WastedTime: `max` in time units, or a share of the makespan (boundIsShare);
  // Intricacy: `max` links; EffortBalance: `tolerance`, a share (0.2 for 20%).
  double bound = 0;
  bool boundIsShare = false;
  // EffortBalance: per action (parallel to Model::actions, or empty), the effort expression
  // (kNone: the action's cost) and its frame size (the action's arguments come first).
  std::vector<uint32_t> effort;
  std::vector<uint32_t> effortFrame;
  // EffortBalance: relative target shares (later entries win); other agents weigh 1.
  std::vector<std::pair<AgentSelector, double>> shares;
  // Intricacy: only links between an agent of between[0] and one of between[1] (pair), and
  // which links: synchronising ones (the default) or only cross-stream ones.
  bool pair = false;
  AgentSelector between[2];
  bool crossStreamOnly = false;
  // UndesirableSequence: steps matched at increasing plan positions, each within `within`
  // of the previous one (-1: any distance), counted in plan actions or, when withinOn is a
  // variable, in actions that have that variable's value among their arguments.
  std::vector<PatternVar> vars;
  std::vector<PatternStepSpec> steps;
  int64_t within = 1;
  uint32_t withinOn = kNone;
  // UndesirableState: a condition (frameSize slots for its quantifiers), at the end or after
  // every action.
  uint32_t condition = kNone;
  uint32_t frameSize = 0;
  bool everyStep = false;
};

// A goal: a totally ordered sequence of ground tasks.
struct GoalTask {
  bool primitive = false;
  uint32_t id = 0;
  std::vector<Value> args;
  std::string text;
};
using Goal = std::vector<GoalTask>;

class Model {
 public:
  // --- vocabulary ---
  std::vector<EntityTypeInfo> types;
  std::vector<AttributeInfo> attributes;
  std::vector<EntityInfo> entities;
  std::vector<std::string> symbols;  // interned strings
  TypeId agentType = 0;
  uint32_t atomCount = 0, setCount = 0;  // attribute storage counts

  // --- code ---
  std::vector<ExprNode> exprs;
  std::vector<uint32_t> lists;  // children of And/Or/Call, task arguments
  std::vector<EffectNode> effects;
  std::vector<uint32_t> effectLists;
  std::vector<FunctionInfo> functions;
  std::vector<ActionSchema> actions;
  std::vector<MethodSchema> methods;
  std::vector<CompoundTask> compoundTasks;

  // --- initial state ---
  std::vector<Value> initialAtoms;              // atomCount * entities.size()
  std::vector<std::vector<Value>> initialSets;  // setCount * entities.size(), each sorted

  // --- social rules ---
  std::vector<SocialRule> socialRules;  // in declaration order, names unique
  std::vector<EntityId> humans;         // the agents `humans {...}` names, sorted
  bool isHuman(EntityId e) const;

  // --- settings and blocks for other modules ---
  std::vector<std::pair<std::string, std::string>> settings;  // timePart, as text
  std::vector<ast::ExtensionBlock> extensions;
  SourceSet sources;
  std::vector<Diagnostic> warnings;

  // --- lookups ---
  TypeId findType(std::string_view name) const;
  EntityId findEntity(std::string_view name) const;
  SymbolId findSymbol(std::string_view text) const;
  AttrId findAttribute(TypeId type, std::string_view name) const;  // searches parents too
  uint32_t findAction(std::string_view name) const;
  uint32_t findCompound(std::string_view name, uint32_t arity) const;
  bool isInstance(EntityId e, TypeId t) const { return instanceOf_[t * entities.size() + e]; }
  bool isAgent(EntityId e) const { return types[entities[e].type].isAgent; }

  size_t atomIndex(AttrId a, EntityId e) const {
    return size_t(attributes[a].storage) * entities.size() + e;
  }
  // A value as text: entity name, string, number, true/false, NULL.
  std::string valueText(ValueType type, Value v) const;

  // Called by the compiler once everything is declared.
  void finalizeLookups();

 private:
  std::unordered_map<std::string, TypeId> typeIndex_;
  std::unordered_map<std::string, EntityId> entityIndex_;
  std::unordered_map<std::string, SymbolId> symbolIndex_;
  std::unordered_map<std::string, uint32_t> actionIndex_;
  std::unordered_map<std::string, uint32_t> compoundIndex_;         // "name/arity"
  std::vector<std::unordered_map<std::string, AttrId>> attrIndex_;  // per type, own attributes
  std::vector<bool> instanceOf_;
  friend class ModelBuilder;
};

// Everything a model is made from.
struct ModelInput {
  std::string domainName = "domain.hatp";
  std::string domainText;
  std::vector<std::pair<std::string, std::string>> states;  // (name, text), applied in order
  std::vector<std::string> functionBindings;                // `name=value` or definitions
  // Extra social rules (a request's): (name, text) holding the items of a socialRules block,
  // with or without the wrapper; compiled with the domain's. Names must not clash.
  std::vector<std::pair<std::string, std::string>> socialRules;
};

// Parses, type-checks and compiles. Throws DiagnosticError (all errors, with positions);
// warnings end up in Model::warnings.
std::shared_ptr<const Model> compileModel(const ModelInput& input,
                                          const FunctionRegistry& registry);

// Compiles a syntax tree built by another front end (the HDDL translator); its locations refer
// to the files in `sources`. Throws DiagnosticError as compileModel does.
std::shared_ptr<const Model> compileProgram(ast::Program program, SourceSet sources,
                                            const FunctionRegistry& registry);

// Parses and resolves a goal text such as `Transport(C1, P21); Transport(C2, P22)`.
// Throws DiagnosticError naming the position in the goal text.
Goal compileGoal(const Model& model, std::string_view goalText);

// Calls fn(child) for each sub-expression of expression `e`, in order (the layout of Op's
// comments); the one walk of that layout for code that inspects expressions.
template <class Fn>
void forEachChild(const Model& m, uint32_t e, Fn&& fn) {
  const ExprNode& n = m.exprs[e];
  auto visit = [&](uint32_t child) {
    if (child != kNone) fn(child);
  };
  switch (n.op) {
    case Op::Const:
    case Op::Var:
      break;
    case Op::AtomGet:
    case Op::SetSize:
    case Op::Neg:
    case Op::Not:
      visit(n.a);
      break;
    case Op::And:
    case Op::Or:
    case Op::Call:
      for (uint32_t i = 0; i < n.b; ++i) visit(m.lists[n.a + i]);
      break;
    case Op::Exist:
      visit(n.b);
      break;
    case Op::Forall:
      visit(n.b);
      visit(n.c);
      break;
    default:  // SetHas and the binary operators
      visit(n.a);
      visit(n.b);
  }
}

}  // namespace hatp
