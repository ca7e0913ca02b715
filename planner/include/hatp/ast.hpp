#pragma once
// Syntax tree of HATP domain and problem text, as written (names unresolved).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "hatp/diagnostics.hpp"

namespace hatp::ast {

struct Expr;
using ExprPtr = std::unique_ptr<Expr>;
using Block = std::vector<ExprPtr>;  // a conjunction `{ c1; c2; }`

struct Expr {
  enum class Kind {
    Int,      // ival
    String,   // text
    Bool,     // ival 0/1
    Null,
    Name,     // text: variable, entity or constant
    Attr,     // args[0].text
    Call,     // text(args...)
    Unary,    // op args[0]   ("!", "-")
    Binary,   // args[0] op args[1]
    Exist,    // EXIST(typeName varName, blocks[0], blocks[1])
    Forall,   // FORALL(typeName varName, blocks[0], blocks[1])
    Or,       // OR{ blocks... }
    Not,      // NOT{ blocks[0] }
    SetLit,   // { args... } (state files only)
  };
  Kind kind = Kind::Null;
  SourceLoc loc;
  int64_t ival = 0;
  std::string text;
  std::string op;
  std::string typeName, varName;
  std::vector<ExprPtr> args;
  std::vector<Block> blocks;
};

struct Param {
  SourceLoc loc;
  std::string typeName;
  std::string name;
};

struct Effect;
using EffectList = std::vector<Effect>;
struct Effect {
  enum class Kind { Assign, Add, Remove, If, Forall, Call };
  Kind kind = Kind::Assign;
  SourceLoc loc;
  ExprPtr target;  // an Attr expression (Assign/Add/Remove), a Call (Call)
  ExprPtr value;
  Block condition;                 // If: the test; Forall: the filter
  EffectList thenEffects, elseEffects;  // If branches; Forall body in thenEffects
  std::string typeName, varName;   // Forall
};

struct TypeDecl {
  SourceLoc loc;
  std::string name;
  std::string parent;  // empty: none
};

struct AttrDecl {
  SourceLoc loc;
  std::string owner;
  bool isStatic = false;
  bool isSet = false;
  std::string typeName;
  std::string name;
};

struct EntityDecl {
  SourceLoc loc;
  std::string name;
  std::string typeName;
};

struct FactAssign {
  SourceLoc loc;
  std::string entity;
  std::string attr;
  bool add = false;  // `<<=` instead of `=`
  ExprPtr value;
};

struct FunctionDecl {
  SourceLoc loc;
  std::string name;
  std::vector<Param> params;
  bool anyArity = false;  // `--function name=3`: a constant whatever the arguments
  ExprPtr body;
};

struct ActionDecl {
  SourceLoc loc;
  std::string name;
  std::vector<Param> params;
  Block preconditions;
  EffectList effects;
  ExprPtr cost;      // may be null: 1
  ExprPtr duration;  // may be null: 1
};

struct Binding {
  enum class Kind { Select, SelectOnce, SelectOrdered };
  SourceLoc loc;
  Kind kind = Kind::Select;
  std::string var;
  std::string typeName;
  Block condition;
  ExprPtr relation;        // SelectOrdered
  bool descending = false;  // SelectOrdered: `<` descending, `>` ascending
};

struct TaskCall {
  SourceLoc loc;
  std::string label;  // empty: unlabelled
  std::string name;
  std::vector<ExprPtr> args;
  std::vector<std::pair<std::string, SourceLoc>> after;  // `> k`
};

struct Decomposition {
  SourceLoc loc;
  std::string name;  // optional: the HDDL method it comes from
  Block preconditions;
  std::vector<Binding> bindings;
  std::vector<TaskCall> tasks;
};

struct MethodDecl {
  SourceLoc loc;
  std::string name;
  std::vector<Param> params;
  bool hasGoal = false;
  Block goal;
  std::vector<Decomposition> decompositions;
};

struct Setting {
  SourceLoc loc;
  std::string name;
  ExprPtr value;
};

// A raw block the core does not interpret (e.g. social rules, handled by a later stage).
struct ExtensionBlock {
  SourceLoc loc;
  std::string keyword;
  uint32_t begin = 0, end = 0;  // byte range of the body in the file text
  uint32_t file = 0;
};

struct Program {
  std::vector<TypeDecl> types;
  std::vector<AttrDecl> attributes;
  std::vector<EntityDecl> entities;
  std::vector<FactAssign> facts;
  std::vector<FunctionDecl> functions;
  std::vector<ActionDecl> actions;
  std::vector<MethodDecl> methods;
  std::vector<Setting> settings;
  std::vector<ExtensionBlock> extensions;
};

}  // namespace hatp::ast
