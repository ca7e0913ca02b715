#pragma once
// The intermediate form of the HDDL translation: the declarations read from the domain and the
// problem, the conditions of methods as formulas of the s-expressions (with a renaming when
// pulled up from a subtask), and the methods kept until every one is read. The translator
// (translator.cpp) fills it; the transformations (pullup.cpp, binding_order.cpp,
// reverse_index.cpp) are passes over it, each with its own statistics.
#include <cstdint>
#include <memory>
#include <set>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "hatp/ast.hpp"
#include "hatp/diagnostics.hpp"
#include "hatp/model.hpp"
#include "hddl/sexpr.hpp"

namespace hatp::hddl {

constexpr uint32_t kMaxNesting = 150;  // formula nesting (the compiler recurses over it)

// Hash maps keyed by std::string that accept std::string_view look-ups without a copy.
struct StringHash {
  using is_transparent = void;
  size_t operator()(std::string_view s) const { return std::hash<std::string_view>()(s); }
};
template <class V>
using NameMap = std::unordered_map<std::string, V, StringHash, std::equal_to<>>;

inline const std::string kWorldType = "__World";
inline const std::string kWorld = "__world";
inline const std::string kPack = "__pack";
inline const std::string kGoalAction = "__goal";
inline const std::string kTopTask = "__top";

struct TypedName {
  std::string name;
  std::string type;  // "" when not given
  SourceLoc loc;
};

struct TypeRec {
  std::string name;
  std::string parent;  // "" : none given
  SourceLoc loc, parentLoc;
  std::string internal;
  uint32_t parentIndex = kNone;
};

struct PredRec {
  std::string name;
  std::vector<std::string> argTypes;  // HDDL type names
  SourceLoc loc;
  bool written = false;
};

struct Signature {
  std::string name;
  std::vector<TypedName> params;
  SourceLoc loc;
};

struct EntityRec {
  std::string name;
  std::string type;
  SourceLoc loc;
};

struct Var {
  std::string name;
  std::string type;  // HDDL type name
};
using Scope = std::vector<Var>;

// A condition of a method or of an initial task network: a formula of `s`, with the variables
// renamed by `rename` (an action's parameters to the subtask's arguments) when it is pulled up
// from a subtask's action; `vars` are its free variables after renaming.
struct Cond {
  const SExprs* s = nullptr;
  uint32_t node = 0;
  std::shared_ptr<const std::unordered_map<std::string, std::string>> rename;
  std::set<std::string> vars;
};

// A literal an action may write: its predicate and the static types of its arguments (""
// unknown). Two literals of one predicate can only be the same fact when the types at each
// position overlap, so `(at ?v ?l)` with ?v a vehicle never changes `(at ?p ?l)` with ?p a
// package (HyperTensioN's "typredicate" split, as a test instead of new predicates).
struct WritePattern {
  std::string pred;
  std::vector<std::string> types;
  std::string key() const {
    std::string k = pred;
    for (const auto& t : types) k += ' ' + t;
    return k;
  }
};

// What a method body needs of an action: its parameters, precondition and what it writes.
struct ActionInfo {
  std::vector<std::string> params;
  uint32_t precondition = kNone;
  std::vector<WritePattern> writes;
};

// A method read from the domain, kept until every method is read: the pullup through compound
// subtasks needs the entry conditions and writes of the tasks they call.
struct PendingMethod {
  ast::MethodDecl md;
  ast::Decomposition dd;
  std::string task;
  std::vector<Cond> own;              // the method's own preconditions
  std::vector<std::string> headVars;  // per task parameter: the method's variable ("" : none)
  std::vector<Var> extra;             // variables bound by the method
  std::set<std::string> used;
  Scope scope, body;
  SourceLoc loc;
  bool total = false;
};

// The declarations of a domain and its problem, with the queries the passes share.
struct Declarations {
  std::vector<TypeRec> types;
  NameMap<uint32_t> typeIndex;
  std::vector<PredRec> preds;
  NameMap<uint32_t> predIndex;
  std::unordered_map<std::string, Signature> tasks;
  std::vector<std::string> taskOrder;
  std::unordered_map<std::string, Signature> actionSigs;
  std::vector<EntityRec> entities;
  NameMap<uint32_t> entityIndex;
  std::unordered_map<std::string, ActionInfo> actionInfo;
  const SExprs* domain = nullptr;

  bool isSubtype(std::string_view t, std::string_view ancestor) const;
  // Types form a tree, so two types have an object in common only when one contains the other.
  bool typesOverlap(const std::string& a, const std::string& b) const;
  // The internal name of a type ("" when unknown).
  std::string internalType(const std::string& name) const;
  // A positive binary atom `(p T1 T2)` of variables and constants: p's record and the two terms
  // after renaming (null when `c` is something else).
  const PredRec* binaryAtom(const Cond& c, std::string_view& first, std::string_view& second) const;
};

const Var* findVar(const Scope& scope, std::string_view name);
// `(and a (and b c))` as [a, b, c]; `()` as [].
void conjuncts(const SExprs& s, uint32_t n, std::vector<uint32_t>& out, uint32_t depth = 0);
// The free variables of a formula (those no quantifier binds).
std::set<std::string> freeVars(const SExprs& s, uint32_t n);
// A condition of the method itself (no renaming).
Cond ownCondition(const SExprs& s, uint32_t n);
// A variable's name under a condition's renaming.
std::string_view renamedBy(const Cond& c, std::string_view a);
// The condition's text after renaming, to leave out a conjunct already there.
void condText(const Cond& c, uint32_t n, std::string& out, uint32_t depth = 0);

}  // namespace hatp::hddl
