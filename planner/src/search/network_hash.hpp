#pragma once
// The keys of the loop check and the failure memory: a compound task with its arguments in a
// state, and the remaining task network after it (the continuation's ground subtasks in
// execution order). The network's hash is memoised per agenda entry (entries are immutable):
// in an array of this class's, cut back with the agenda.
#include <algorithm>
#include <bit>
#include <cstdint>
#include <vector>

#include "hatp/model.hpp"
#include "hatp/state.hpp"
#include "remaining_subtasks.hpp"
#include "stacks.hpp"

namespace hatp::engine {

class NetworkHash {
 public:
  NetworkHash(const Model& model, const State& state, const std::vector<Agenda>& agenda,
              const std::vector<Value>& values)
      : m_(model), state_(state), agenda_(agenda), values_(values) {
    memo_.reserve(256);
  }

  // (state, task, arguments, continuation): never 0 (the empty cache slot).
  [[gnu::always_inline]] uint64_t networkKey(uint32_t compound, uint32_t args, uint32_t argc,
                                             uint32_t cont) {
    // Entries pushed since the last call are unknown (truncate() cut the stale ones).
    if (known_ < agenda_.size()) forgetNew();
    return combine(taskInState(compound, args, argc, state_.fingerprint()), agendaHash(cont)) | 1;
  }
  // (state, task, arguments), salted apart from the network keys: never 0.
  uint64_t groundTaskKey(uint32_t compound, uint32_t args, uint32_t argc) const {
    return taskInState(compound, args, argc, state_.fingerprint() ^ 0x7461736b6661696cull) | 1;
  }
  // The agenda was cut back to `size` entries.
  void truncate(size_t size) {
    if (known_ > size) known_ = size;
  }
  // What networkKey hashes besides the state, as a list of values that two networks share
  // exactly when networkKey hashes the same input: the duplicate detection's exact check.
  void appendNetwork(uint32_t compound, uint32_t args, uint32_t argc, uint32_t cont,
                     std::vector<Value>& out) const;

 private:
  uint64_t taskInState(uint32_t compound, uint32_t args, uint32_t argc, uint64_t state) const {
    uint64_t h = combine(state, compound);
    for (uint32_t k = 0; k < argc; ++k) h = combine(h, static_cast<uint64_t>(values_[args + k]));
    return h;
  }
  uint64_t agendaHash(uint32_t i);
  uint64_t bodyHash(const Agenda& a, uint64_t h) const;
  uint64_t taskHash(const Agenda& a, const TaskRef& t, uint64_t h) const;
  uint64_t frameHash(const Agenda& a) const;

  const Model& m_;
  const State& state_;
  const std::vector<Agenda>& agenda_;
  const std::vector<Value>& values_;
  // Marks the entries pushed since the last call unknown.
  void forgetNew() {
    if (memo_.size() < agenda_.size()) memo_.resize(std::max(agenda_.size(), 2 * memo_.size()));
    std::fill(memo_.begin() + static_cast<std::ptrdiff_t>(known_),
              memo_.begin() + static_cast<std::ptrdiff_t>(agenda_.size()), 0);
    known_ = agenda_.size();
  }

  // Per agenda entry: its remaining network's hash, 0: not yet. Entries from known_ on are
  // stale (cut back with the agenda) and cleared before use.
  std::vector<uint64_t> memo_;
  size_t known_ = 0;
  std::vector<uint32_t> chain_;
};

// The remaining task network from agenda entry i: its ground subtasks in order, then its
// continuation's. Memoised per entry, from the first one known on.
[[gnu::always_inline]] inline uint64_t NetworkHash::agendaHash(uint32_t i) {
  chain_.clear();
  for (uint32_t j = i; j != kNone && memo_[j] == 0; j = agenda_[j].next) chain_.push_back(j);
  uint64_t h = 0x51ed270b27d3a1f5ull;
  if (!chain_.empty()) {
    uint32_t after = agenda_[chain_.back()].next;
    if (after != kNone) h = memo_[after];
  } else if (i != kNone) {
    return memo_[i];
  }
  for (size_t k = chain_.size(); k-- > 0;) {
    h = bodyHash(agenda_[chain_[k]], h) | 1;
    memo_[chain_[k]] = h;
  }
  return h;
}

inline uint64_t NetworkHash::bodyHash(const Agenda& a, uint64_t h) const {
  if (!a.body) return combine(combine(h, 0x726f6f74ull), a.done);
  const DecompositionSchema& d = *a.body;
  // A partial order's remaining tasks are identified by the body and what is done.
  if (!d.sequential && !d.totallyOrdered && std::popcount(d.allTasks & ~a.done) > 1)
    return combine(combine(combine(h, reinterpret_cast<uintptr_t>(&d)), a.done), frameHash(a));
  // Otherwise the ground tasks in execution order.
  forEachRemainingSubtask(d, a.done, SubtaskOrder::Execution,
                          [&](uint32_t i) { h = taskHash(a, d.tasks[i], h); });
  return h;
}

// One ground subtask of a body: the task and its arguments.
inline uint64_t NetworkHash::taskHash(const Agenda& a, const TaskRef& t, uint64_t h) const {
  h = combine(h, (uint64_t(t.primitive) << 32) | t.id);
  for (uint32_t k = 0; k < t.argsCount; ++k) {
    uint32_t e = m_.lists[t.argsBegin + k];
    const ExprNode& n = m_.exprs[e];
    if (n.op == Op::Var)
      h = combine(h, static_cast<uint64_t>(values_[a.env + n.a]));
    else if (n.op == Op::Const)
      h = combine(h, static_cast<uint64_t>(n.imm));
    else  // evaluated when the task starts: the expression and its frame
      h = combine(combine(h, e), frameHash(a));
  }
  return h;
}

inline void NetworkHash::appendNetwork(uint32_t compound, uint32_t args, uint32_t argc,
                                       uint32_t cont, std::vector<Value>& out) const {
  out.push_back(compound);
  out.insert(out.end(), values_.begin() + args, values_.begin() + args + argc);
  auto frame = [&](const Agenda& a) {
    uint32_t size = a.method == kNone ? 0 : m_.methods[a.method].frameSize;
    out.push_back(size);
    out.insert(out.end(), values_.begin() + a.env, values_.begin() + a.env + size);
  };
  for (uint32_t j = cont; j != kNone; j = agenda_[j].next) {
    const Agenda& a = agenda_[j];
    if (!a.body) {  // the root: the goal tasks from `done` on
      out.push_back(-1);
      out.push_back(static_cast<Value>(a.done));
      continue;
    }
    const DecompositionSchema& d = *a.body;
    if (!d.sequential && !d.totallyOrdered && std::popcount(d.allTasks & ~a.done) > 1) {
      out.push_back(-2);
      out.push_back(static_cast<Value>(reinterpret_cast<uintptr_t>(&d)));
      out.push_back(static_cast<Value>(a.done));
      frame(a);
      continue;
    }
    forEachRemainingSubtask(d, a.done, SubtaskOrder::Execution, [&](uint32_t i) {
      const TaskRef& t = d.tasks[i];
      out.push_back(static_cast<Value>((uint64_t(t.primitive) << 32) | t.id));
      for (uint32_t k = 0; k < t.argsCount; ++k) {
        uint32_t e = m_.lists[t.argsBegin + k];
        const ExprNode& n = m_.exprs[e];
        if (n.op == Op::Var || n.op == Op::Const) {
          out.push_back(0);
          out.push_back(n.op == Op::Var ? values_[a.env + n.a] : n.imm);
        } else {  // evaluated when the task starts: the expression and its frame
          out.push_back(1);
          out.push_back(e);
          frame(a);
        }
      }
    });
  }
}

inline uint64_t NetworkHash::frameHash(const Agenda& a) const {
  uint64_t h = 0x6672616d65ull;
  uint32_t size = a.method == kNone ? 0 : m_.methods[a.method].frameSize;
  for (uint32_t k = 0; k < size; ++k) h = combine(h, static_cast<uint64_t>(values_[a.env + k]));
  return h;
}

}  // namespace hatp::engine
