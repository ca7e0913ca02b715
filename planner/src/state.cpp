#include "hatp/state.hpp"

#include <algorithm>

namespace hatp {

State::State(const Model& model)
    : model_(&model), atoms_(model.initialAtoms), sets_(model.initialSets) {
  trail_.reserve(1024);
  for (size_t i = 0; i < atoms_.size(); ++i) zobrist_ ^= atomKey(i, atoms_[i]);
  for (size_t i = 0; i < sets_.size(); ++i)
    for (Value v : sets_[i]) zobrist_ ^= elementKey(i, v);
}

bool State::setHas(AttrId attr, EntityId entity, Value v) const {
  const auto& s = sets_[setIndex(attr, entity)];
  return std::binary_search(s.begin(), s.end(), v);
}

bool State::assign(AttrId attr, EntityId entity, Value v) {
  size_t i = model_->atomIndex(attr, entity);
  if (atoms_[i] == v) return false;
  trail_.push_back({Kind::Atom, static_cast<uint32_t>(i), atoms_[i], nullptr});
  zobrist_ ^= atomKey(i, atoms_[i]) ^ atomKey(i, v);
  atoms_[i] = v;
  return true;
}

bool State::insert(AttrId attr, EntityId entity, Value v) {
  size_t i = setIndex(attr, entity);
  auto& s = sets_[i];
  auto it = std::lower_bound(s.begin(), s.end(), v);
  if (it != s.end() && *it == v) return false;
  s.insert(it, v);
  zobrist_ ^= elementKey(i, v);
  trail_.push_back({Kind::SetInserted, static_cast<uint32_t>(i), v, nullptr});
  return true;
}

bool State::erase(AttrId attr, EntityId entity, Value v) {
  size_t i = setIndex(attr, entity);
  auto& s = sets_[i];
  auto it = std::lower_bound(s.begin(), s.end(), v);
  if (it == s.end() || *it != v) return false;
  s.erase(it);
  zobrist_ ^= elementKey(i, v);
  trail_.push_back({Kind::SetErased, static_cast<uint32_t>(i), v, nullptr});
  return true;
}

void State::pushUndo(Undoable* target, uint64_t token) {
  trail_.push_back({Kind::Custom, 0, static_cast<Value>(token), target});
}

void State::undoTo(size_t mark) {
  while (trail_.size() > mark) {
    const Entry& e = trail_.back();
    switch (e.kind) {
      case Kind::Atom:
        zobrist_ ^= atomKey(e.index, atoms_[e.index]) ^ atomKey(e.index, e.value);
        atoms_[e.index] = e.value;
        break;
      case Kind::SetInserted: {
        auto& s = sets_[e.index];
        s.erase(std::lower_bound(s.begin(), s.end(), e.value));
        zobrist_ ^= elementKey(e.index, e.value);
        break;
      }
      case Kind::SetErased: {
        auto& s = sets_[e.index];
        s.insert(std::lower_bound(s.begin(), s.end(), e.value), e.value);
        zobrist_ ^= elementKey(e.index, e.value);
        break;
      }
      case Kind::Custom: e.target->undo(static_cast<uint64_t>(e.value)); break;
    }
    trail_.pop_back();
  }
}

void State::appendContents(std::vector<Value>& out) const {
  out.insert(out.end(), atoms_.begin(), atoms_.end());
  for (const auto& s : sets_) {
    out.push_back(static_cast<Value>(s.size()));
    out.insert(out.end(), s.begin(), s.end());
  }
}

bool State::sameContents(std::span<const Value> contents) const {
  if (contents.size() < atoms_.size() ||
      !std::equal(atoms_.begin(), atoms_.end(), contents.begin()))
    return false;
  size_t at = atoms_.size();
  for (const auto& s : sets_) {
    if (at >= contents.size() || contents[at] != static_cast<Value>(s.size()) ||
        contents.size() - at - 1 < s.size())
      return false;
    if (!std::equal(s.begin(), s.end(), contents.begin() + static_cast<std::ptrdiff_t>(at + 1)))
      return false;
    at += 1 + s.size();
  }
  return at == contents.size();
}

uint64_t State::hash() const {
  uint64_t h = 1469598103934665603ull;
  auto mix = [&h](uint64_t v) {
    h ^= v + 0x9e3779b97f4a7c15ull + (h << 6) + (h >> 2);
  };
  for (Value v : atoms_) mix(static_cast<uint64_t>(v));
  for (const auto& s : sets_) {
    mix(s.size());
    for (Value v : s) mix(static_cast<uint64_t>(v));
  }
  return h;
}

}  // namespace hatp
