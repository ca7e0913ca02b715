#pragma once
// Evaluation of compiled conditions, expressions and effects against a State.
#include <bit>
#include <memory>
#include <stdexcept>
#include <vector>

#include "hatp/model.hpp"
#include "hatp/state.hpp"

namespace hatp {

// A run-time error in user code (division by zero, effect on NULL...), with its position.
class EvalError : public std::runtime_error {
 public:
  EvalError(SourceLoc loc, const std::string& message) : std::runtime_error(message), loc(loc) {}
  SourceLoc loc;
};

// Which (attribute, entity) pairs an evaluation read and wrote: causal links, belief updates.
struct AccessLog {
  struct Access {
    AttrId attr;
    EntityId entity;
    bool operator==(const Access&) const = default;
  };
  std::vector<Access> reads, writes;
  void clear() {
    reads.clear();
    writes.clear();
  }
};

inline double valueAsDouble(BaseKind kind, Value v) {
  return kind == BaseKind::Number ? std::bit_cast<double>(v) : static_cast<double>(v);
}
inline Value doubleAsValue(double d) { return std::bit_cast<Value>(d); }

// `a op b` for the ordering comparisons (Lt, Le, Gt, Ge) of two numbers.
inline bool compareNumbers(Op op, double a, double b) {
  switch (op) {
    case Op::Lt:
      return a < b;
    case Op::Le:
      return a <= b;
    case Op::Gt:
      return a > b;
    default:
      return a >= b;
  }
}

class Evaluator {
 public:
  Evaluator(const Model& model, State& state) : model_(model), state_(state) {}

  Value eval(uint32_t expr, Value* frame);
  bool test(uint32_t expr, Value* frame) { return expr == kNone || eval(expr, frame) != 0; }
  // A numeric expression (cost, duration, relation) as a double; `fallback` when expr is kNone.
  double number(uint32_t expr, Value* frame, double fallback);
  void applyEffects(uint32_t begin, uint32_t end, Value* frame);

  State& state() { return state_; }

  // Optional recording of what is read and written.
  AccessLog* log = nullptr;
  // Passed to external functions (which geometric alternative the search wants).
  uint32_t alternative = 0;
  // Set when an external function says it could offer another alternative.
  bool moreAlternatives = false;
  // Receives attachments returned by external functions, when not null.
  std::vector<std::shared_ptr<const Attachment>>* attachments = nullptr;

 private:
  Value callFunction(const ExprNode& node, Value* frame);
  void applyEffect(uint32_t effect, Value* frame);
  EntityId objectOf(uint32_t expr, Value* frame, SourceLoc loc, const char* what);

  const Model& model_;
  State& state_;
  std::vector<Value> scratch_;  // FORALL effect bindings, stack discipline
  int callDepth_ = 0;
};

}  // namespace hatp
