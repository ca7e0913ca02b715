#pragma once
#include <cstdint>
#include <limits>

namespace hatp {

// Every runtime value is one 64-bit word; its meaning comes from the static type:
// an entity id, an interned string id, 0/1 for bool, or an integer. NULL is a sentinel.
using Value = int64_t;
constexpr Value kNull = std::numeric_limits<int64_t>::min();

using TypeId = uint32_t;
using EntityId = uint32_t;
using AttrId = uint32_t;
using SymbolId = uint32_t;
constexpr uint32_t kNone = std::numeric_limits<uint32_t>::max();

enum class BaseKind : uint8_t { Int, Bool, String, Entity, Number, Void };

struct ValueType {
  BaseKind kind = BaseKind::Void;
  TypeId entityType = kNone;  // for Entity
  bool operator==(const ValueType&) const = default;
  static ValueType integer() { return {BaseKind::Int, kNone}; }
  static ValueType boolean() { return {BaseKind::Bool, kNone}; }
  static ValueType string() { return {BaseKind::String, kNone}; }
  static ValueType number() { return {BaseKind::Number, kNone}; }
  static ValueType entity(TypeId t) { return {BaseKind::Entity, t}; }
};

}  // namespace hatp
