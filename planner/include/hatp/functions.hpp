#pragma once
// External functions: costs, durations, SELECTORDERED relations and evaluable predicates.
// A registry maps names to implementations; the compiler resolves every call at load time.
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include "hatp/value.hpp"

namespace hatp {

class Model;
class State;

// What a geometric (or any) evaluable predicate computed, attached to the action in the plan.
struct Attachment {
  virtual ~Attachment() = default;
  virtual std::string toJson() const = 0;  // a JSON value
};

struct FunctionCall {
  const Model& model;
  const State& state;
  std::span<const Value> args;
  // For evaluable predicates that can offer several solutions (e.g. grasps), which one the
  // search asks for: 0 first, then 1, 2... on backtracking.
  uint32_t alternative = 0;
};

struct FunctionResult {
  double number = 0;  // the value (bool: 0 or 1)
  std::shared_ptr<const Attachment> attachment;
  bool moreAlternatives = false;
};

// A function implemented in C++.
class ExternalFunction {
 public:
  virtual ~ExternalFunction() = default;
  // Declared result: Int, Bool or Number. Entities/strings are not returned by functions.
  virtual BaseKind resultKind() const { return BaseKind::Number; }
  // -1: any number of arguments.
  virtual int arity() const { return -1; }
  virtual FunctionResult call(const FunctionCall& call) const = 0;
};

class FunctionRegistry {
 public:
  FunctionRegistry();  // with the built-ins abs, min, max
  void add(std::string name, std::shared_ptr<const ExternalFunction> fn);
  // Convenience for plain C++ callables returning a number.
  void addSimple(std::string name, BaseKind result, int arity,
                 std::function<double(std::span<const Value>)> fn);
  const ExternalFunction* find(const std::string& name) const;
  std::shared_ptr<const ExternalFunction> share(const std::string& name) const;
  // Loads a shared library exporting `extern "C" void hatp_register_functions(FunctionRegistry&)`.
  // Throws std::runtime_error with the reason on failure.
  void loadPlugin(const std::string& path);

 private:
  std::unordered_map<std::string, std::shared_ptr<const ExternalFunction>> functions_;
};

}  // namespace hatp

extern "C" {
typedef void (*hatp_register_functions_fn)(hatp::FunctionRegistry&);
}
