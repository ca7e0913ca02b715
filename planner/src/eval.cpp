#include "hatp/eval.hpp"

#include <array>

namespace hatp {
namespace {

constexpr int kMaxCallDepth = 64;
constexpr uint32_t kMaxFunctionFrame = 64;

bool isNumber(const ExprNode& n) {
  return n.type.kind == BaseKind::Number;
}

}  // namespace

EntityId Evaluator::objectOf(uint32_t expr, Value* frame, SourceLoc loc, const char* what) {
  Value obj = eval(expr, frame);
  if (obj == kNull) throw EvalError(loc, std::string(what) + " on NULL");
  return static_cast<EntityId>(obj);
}

Value Evaluator::eval(uint32_t index, Value* frame) {
  const ExprNode& n = model_.exprs[index];
  switch (n.op) {
    case Op::Const:
      return n.imm;
    case Op::Var:
      return frame[n.a];
    case Op::AtomGet: {
      Value obj = eval(n.a, frame);
      if (obj == kNull) return kNull;
      auto attr = static_cast<AttrId>(n.imm);
      if (log) log->reads.push_back({attr, static_cast<EntityId>(obj)});
      return state_.atom(attr, static_cast<EntityId>(obj));
    }
    case Op::SetHas: {
      Value elem = eval(n.a, frame);
      Value obj = eval(n.b, frame);
      if (obj == kNull) return 0;
      auto attr = static_cast<AttrId>(n.imm);
      if (log) log->reads.push_back({attr, static_cast<EntityId>(obj)});
      return state_.setHas(attr, static_cast<EntityId>(obj), elem) ? 1 : 0;
    }
    case Op::SetSize: {
      Value obj = eval(n.a, frame);
      if (obj == kNull) return 0;
      auto attr = static_cast<AttrId>(n.imm);
      if (log) log->reads.push_back({attr, static_cast<EntityId>(obj)});
      return static_cast<Value>(state_.set(attr, static_cast<EntityId>(obj)).size());
    }
    case Op::Eq:
    case Op::Ne: {
      const ExprNode& l = model_.exprs[n.a];
      const ExprNode& r = model_.exprs[n.b];
      Value a = eval(n.a, frame), b = eval(n.b, frame);
      bool eq;
      if (isNumber(l) || isNumber(r)) {
        eq = valueAsDouble(l.type.kind, a) == valueAsDouble(r.type.kind, b);
      } else {
        eq = a == b;
      }
      return (n.op == Op::Eq) == eq ? 1 : 0;
    }
    case Op::Lt:
    case Op::Le:
    case Op::Gt:
    case Op::Ge: {
      const ExprNode& l = model_.exprs[n.a];
      const ExprNode& r = model_.exprs[n.b];
      Value av = eval(n.a, frame), bv = eval(n.b, frame);
      if (av == kNull || bv == kNull) return 0;
      return compareNumbers(n.op, valueAsDouble(l.type.kind, av), valueAsDouble(r.type.kind, bv));
    }
    case Op::Add:
    case Op::Sub:
    case Op::Mul:
    case Op::Div:
    case Op::Mod: {
      const ExprNode& l = model_.exprs[n.a];
      const ExprNode& r = model_.exprs[n.b];
      Value av = eval(n.a, frame), bv = eval(n.b, frame);
      if (av == kNull || bv == kNull) throw EvalError(n.loc, "arithmetic on NULL");
      if (isNumber(n)) {
        double a = valueAsDouble(l.type.kind, av), b = valueAsDouble(r.type.kind, bv);
        switch (n.op) {
          case Op::Add:
            return doubleAsValue(a + b);
          case Op::Sub:
            return doubleAsValue(a - b);
          case Op::Mul:
            return doubleAsValue(a * b);
          case Op::Div:
            if (b == 0) throw EvalError(n.loc, "division by zero");
            return doubleAsValue(a / b);
          default:
            throw EvalError(n.loc, "'%' needs integers");
        }
      }
      // 64-bit integers without their least value (NULL): a result outside is a run-time
      // error, not a wrapped number (docs/language.md, "Integers").
      Value out;
      bool overflow = false;
      switch (n.op) {
        case Op::Add:
          overflow = __builtin_add_overflow(av, bv, &out);
          break;
        case Op::Sub:
          overflow = __builtin_sub_overflow(av, bv, &out);
          break;
        case Op::Mul:
          overflow = __builtin_mul_overflow(av, bv, &out);
          break;
        case Op::Div:
          if (bv == 0) throw EvalError(n.loc, "division by zero");
          return av / bv;  // |av / bv| <= |av|: never out of range (av is not NULL)
        default:
          if (bv == 0) throw EvalError(n.loc, "modulo by zero");
          if (bv == -1) return 0;
          return av % bv;
      }
      if (overflow || out == kNull)
        throw EvalError(n.loc, "integer overflow: " + std::to_string(av) +
                                   (n.op == Op::Add   ? " + "
                                    : n.op == Op::Sub ? " - "
                                                      : " * ") +
                                   std::to_string(bv) + " is out of the 64-bit range");
      return out;
    }
    case Op::Neg: {
      Value v = eval(n.a, frame);
      if (v == kNull) throw EvalError(n.loc, "arithmetic on NULL");
      if (isNumber(n)) return doubleAsValue(-std::bit_cast<double>(v));
      return -v;  // v is not NULL (the least value), so -v is in range
    }
    case Op::And:
      for (uint32_t i = 0; i < n.b; ++i)
        if (!eval(model_.lists[n.a + i], frame)) return 0;
      return 1;
    case Op::Or:
      for (uint32_t i = 0; i < n.b; ++i)
        if (eval(model_.lists[n.a + i], frame)) return 1;
      return 0;
    case Op::Not:
      return eval(n.a, frame) ? 0 : 1;
    case Op::Exist: {
      Value saved = frame[n.a];
      for (EntityId e : model_.types[static_cast<TypeId>(n.imm)].members) {
        frame[n.a] = e;
        if (eval(n.b, frame)) {
          frame[n.a] = saved;
          return 1;
        }
      }
      frame[n.a] = saved;
      return 0;
    }
    case Op::Forall: {
      Value saved = frame[n.a];
      for (EntityId e : model_.types[static_cast<TypeId>(n.imm)].members) {
        frame[n.a] = e;
        if (test(n.b, frame) && !eval(n.c, frame)) {
          frame[n.a] = saved;
          return 0;
        }
      }
      frame[n.a] = saved;
      return 1;
    }
    case Op::Call:
      return callFunction(n, frame);
  }
  return 0;
}

Value Evaluator::callFunction(const ExprNode& n, Value* frame) {
  const FunctionInfo& fn = model_.functions[static_cast<uint32_t>(n.imm)];
  if (++callDepth_ > kMaxCallDepth) {
    --callDepth_;
    throw EvalError(n.loc, "function '" + fn.name + "' nests more than 64 calls deep");
  }
  struct Leave {
    int& d;
    ~Leave() { --d; }
  } leave{callDepth_};
  std::array<Value, kMaxFunctionFrame> local;
  uint32_t argc = std::min<uint32_t>(n.b, kMaxFunctionFrame);
  for (uint32_t i = 0; i < argc; ++i) local[i] = eval(model_.lists[n.a + i], frame);
  if (fn.external) {
    FunctionResult r = fn.external->call(
        FunctionCall{model_, state_, std::span<const Value>(local.data(), argc), alternative});
    if (r.moreAlternatives) moreAlternatives = true;
    if (r.attachment && attachments) attachments->push_back(std::move(r.attachment));
    switch (n.type.kind) {
      case BaseKind::Number:
        return doubleAsValue(r.number);
      case BaseKind::Bool:
        return r.number != 0 ? 1 : 0;
      default:
        return static_cast<Value>(r.number);
    }
  }
  Value v = eval(fn.body, local.data());
  const ExprNode& body = model_.exprs[fn.body];
  // The call node's type may be wider (Number) than the body's (Int).
  if (n.type.kind == BaseKind::Number && body.type.kind != BaseKind::Number && v != kNull)
    return doubleAsValue(static_cast<double>(v));
  return v;
}

double Evaluator::number(uint32_t expr, Value* frame, double fallback) {
  if (expr == kNone) return fallback;
  Value v = eval(expr, frame);
  if (v == kNull) throw EvalError(model_.exprs[expr].loc, "numeric expression is NULL");
  return valueAsDouble(model_.exprs[expr].type.kind, v);
}

void Evaluator::applyEffects(uint32_t begin, uint32_t end, Value* frame) {
  for (uint32_t i = begin; i < end; ++i) applyEffect(model_.effectLists[i], frame);
}

void Evaluator::applyEffect(uint32_t index, Value* frame) {
  const EffectNode& e = model_.effects[index];
  switch (e.op) {
    case EffOp::Assign: {
      EntityId obj = objectOf(e.object, frame, e.loc, "assignment");
      Value v = eval(e.value, frame);
      if (log) log->writes.push_back({e.attr, obj});
      state_.assign(e.attr, obj, v);
      return;
    }
    case EffOp::Add:
    case EffOp::Remove: {
      EntityId obj = objectOf(e.object, frame, e.loc, e.op == EffOp::Add ? "'<<='" : "'=>>'");
      Value v = eval(e.value, frame);
      if (v == kNull) {
        if (e.op == EffOp::Remove) return;  // removing nothing
        throw EvalError(e.loc, "adding NULL to a set");
      }
      if (log) log->writes.push_back({e.attr, obj});
      if (e.op == EffOp::Add)
        state_.insert(e.attr, obj, v);
      else
        state_.erase(e.attr, obj, v);
      return;
    }
    case EffOp::If:
      if (test(e.condition, frame))
        applyEffects(e.thenBegin, e.thenEnd, frame);
      else
        applyEffects(e.elseBegin, e.elseEnd, frame);
      return;
    case EffOp::Forall: {
      size_t base = scratch_.size();
      for (EntityId ent : model_.types[e.type].members) {
        frame[e.slot] = ent;
        if (test(e.condition, frame)) scratch_.push_back(ent);
      }
      for (size_t i = base; i < scratch_.size(); ++i) {
        frame[e.slot] = scratch_[i];
        applyEffects(e.thenBegin, e.thenEnd, frame);
      }
      scratch_.resize(base);
      return;
    }
    case EffOp::Call:
      eval(e.value, frame);
      return;
  }
}

}  // namespace hatp
