#pragma once
// The world state of one search: dense arrays of atoms and sorted sets, with an undo trail.
// Backtracking undoes changes entry by entry; the state is never copied in the search.
#include <cstdint>
#include <span>
#include <vector>

#include "hatp/model.hpp"

namespace hatp {

// Something outside the state (beliefs, geometry) whose changes are undone with the trail.
class Undoable {
 public:
  virtual ~Undoable() = default;
  virtual void undo(uint64_t token) = 0;
};

class State {
 public:
  explicit State(const Model& model);
  State(const State&) = default;  // explicit copies only (snapshots), never in the search
  State& operator=(const State&) = default;

  const Model& model() const { return *model_; }

  Value atom(AttrId attr, EntityId entity) const { return atoms_[model_->atomIndex(attr, entity)]; }
  std::span<const Value> set(AttrId attr, EntityId entity) const {
    return sets_[setIndex(attr, entity)];
  }
  bool setHas(AttrId attr, EntityId entity, Value v) const;

  // Trailed changes. Return whether anything changed.
  bool assign(AttrId attr, EntityId entity, Value v);
  bool insert(AttrId attr, EntityId entity, Value v);
  bool erase(AttrId attr, EntityId entity, Value v);
  // Untrailed initial set-up (problem loading, server updates): clears nothing else.
  void setInitialAtom(AttrId attr, EntityId entity, Value v) {
    size_t i = model_->atomIndex(attr, entity);
    zobrist_ ^= atomKey(i, atoms_[i]) ^ atomKey(i, v);
    atoms_[i] = v;
  }

  size_t mark() const { return trail_.size(); }
  void undoTo(size_t mark);
  void pushUndo(Undoable* target, uint64_t token);
  // Forget the trail (e.g. after a plan is executed): the current values become the base.
  void commit() { trail_.clear(); }

  bool operator==(const State& other) const { return atoms_ == other.atoms_ && sets_ == other.sets_; }
  // 64-bit hash of the contents (for loop detection and caches).
  uint64_t hash() const;
  // The same contents as an incrementally kept Zobrist-style hash (XOR of one key per atom
  // value and per set element), updated by every change and undo: O(1) to read in the search.
  uint64_t fingerprint() const { return zobrist_; }
  // The contents as one flat list (the atoms, then each set's size and elements), and whether
  // this state's contents are exactly such a list: exact state comparisons (the search's
  // duplicate detection) without copying State objects.
  void appendContents(std::vector<Value>& out) const;
  bool sameContents(std::span<const Value> contents) const;

 private:
  size_t setIndex(AttrId attr, EntityId entity) const {
    return size_t(model_->attributes[attr].storage) * model_->entities.size() + entity;
  }
  enum class Kind : uint8_t { Atom, SetInserted, SetErased, Custom };
  struct Entry {
    Kind kind;
    uint32_t index;  // atom or set index
    Value value;     // old atom value, or the element; Custom: token
    Undoable* target;
  };
  static uint64_t mixKey(uint64_t x) {
    x += 0x9e3779b97f4a7c15ull;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
    return x ^ (x >> 31);
  }
  static uint64_t atomKey(size_t i, Value v) {
    return mixKey((static_cast<uint64_t>(i) << 1) * 0xff51afd7ed558ccdull ^ static_cast<uint64_t>(v));
  }
  static uint64_t elementKey(size_t i, Value v) {
    return mixKey(((static_cast<uint64_t>(i) << 1) | 1) * 0xc4ceb9fe1a85ec53ull ^ static_cast<uint64_t>(v));
  }
  const Model* model_;
  uint64_t zobrist_ = 0;
  std::vector<Value> atoms_;
  std::vector<std::vector<Value>> sets_;
  std::vector<Entry> trail_;
};

}  // namespace hatp
