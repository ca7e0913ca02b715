#pragma once
// The failure memory, mode First with a world-only search (no judge, no hooks):
// - the failure cache (SearchOptions::failureCacheEntries): a (state, task, arguments,
//   remaining network) whose whole subtree failed is pruned when met again;
// - failed tasks (SearchOptions::pruneFailedTasks): a (state, task, arguments) whose every
//   decomposition failed before the task completed, whatever followed it, is pruned under any
//   continuation;
// - re-runs: with failed tasks, records that relied on a loop or repeated-ancestor prune
//   against an older expansion are kept under a salt (a left recursion becomes a depth-first
//   graph search); when one was used and the search ends without a plan, it runs again from
//   scratch without them, so the answer is that of the search without the switch.
//
// The path: one entry per compound expansion on the current branch, in order; entry i's
// subtree is everything after it. minRef is the oldest entry a prune in that subtree relied on
// (Verdict::reliesOn): an entry's failure is context-free, so recordable, when minRef >= i.
// contDependent is set when a prune in the subtree depended on the continuation (then the
// task's own failure is not known). agendaMark is the agenda's size at the expansion: the
// task's subtree runs in entries from there on, its continuation below, so the task ran to its
// end once the engine stepped an entry below the mark (the lowest since the last push is
// `lowest_`, saved in lowestBefore while the entry is on the path).
#include <algorithm>
#include <cstdint>
#include <vector>

#include "hatp/model.hpp"
#include "verdict.hpp"

namespace hatp::engine {

class FailureMemory {
 public:
  struct Stats {
    uint64_t cacheHits = 0;         // SearchStats::cacheHits
    uint64_t failedTaskPrunes = 0;  // SearchStats::failedTaskPrunes
  };

  // A table of up to `entries` keys; failedTasks: also the failed tasks and their re-run.
  void prepare(uint32_t entries, bool failedTasks);
  bool on() const { return on_; }
  bool failedTasksOn() const { return failedTasks_; }

  // The prunes, before the expansion is pushed.
  Verdict checkTask(uint64_t taskKey) {
    bool tainted = false;
    if (failedBefore(taskKey) || (tainted_ && (tainted = failedBefore(taskKey ^ kTaintedSalt)))) {
      ++stats_.failedTaskPrunes;
      usedTainted_ |= tainted;
      return Verdict::prune();
    }
    return Verdict::keep();
  }
  Verdict checkNetwork(uint64_t key) {
    if (!failedBefore(key)) return Verdict::keep();
    ++stats_.cacheHits;
    return Verdict::pruneOnContinuation();
  }

  // What a prune under the innermost expansion relied on: the only use of a Verdict's
  // dependencies.
  void note(const Verdict& v) {
    if (entries_.empty()) return;
    Entry& e = entries_.back();
    e.minRef = std::min(e.minRef, v.reliesOn);
    e.contDependent |= v.onContinuation;
  }
  // The engine steps agenda entry `agendaIndex`.
  void onStep(uint32_t agendaIndex) { lowest_ = std::min(lowest_, agendaIndex); }
  // An expansion (network key, ground task key or 0) with the agenda at `agendaSize` entries.
  void push(uint64_t key, uint64_t taskKey, uint32_t agendaSize) {
    auto index = static_cast<int64_t>(entries_.size());
    entries_.push_back({key, index, taskKey, agendaSize, lowest_, false});
    lowest_ = kNone;
  }
  // Backtracking past the innermost expansion: its whole subtree failed.
  void pop();
  // The search's stacks were emptied (the records stay).
  void clearPath() {
    entries_.clear();
    lowest_ = kNone;
  }
  // The search ended without a plan having used a record that relied on a prune of its branch:
  // it must run again without them.
  bool rerunWanted() const { return tainted_ && usedTainted_; }
  void startSoundRun();
  const Stats& stats() const { return stats_; }

 private:
  struct Entry {
    uint64_t key;
    int64_t minRef;
    uint64_t taskKey;
    uint32_t agendaMark, lowestBefore;
    bool contDependent;
  };
  // Failed tasks that relied on a prune of the branch are kept under this salt.
  static constexpr uint64_t kTaintedSalt = 0x5a17ed0000000000ull;

  void record(uint64_t key);
  void place(uint64_t key) {
    size_t i = key & (failures_.size() - 1) & ~size_t(1);
    failures_[failures_[i] == 0 || failures_[i] == key ? i : i + 1] = key;
  }
  bool failedBefore(uint64_t key) const {
    size_t i = key & (failures_.size() - 1) & ~size_t(1);
    return failures_[i] == key || failures_[i + 1] == key;
  }

  bool on_ = false, failedTasks_ = false;
  bool tainted_ = false, usedTainted_ = false;  // keeping tainted records; one was used
  std::vector<Entry> entries_;
  uint32_t lowest_ = kNone;         // the lowest agenda entry stepped since the last push
  std::vector<uint64_t> failures_;  // keys of failed expansions, 2-way buckets, 0: empty
  size_t failuresMax_ = 0, failureCount_ = 0;
  Stats stats_;
};

inline void FailureMemory::pop() {
  const Entry e = entries_.back();
  const auto index = static_cast<int64_t>(entries_.size() - 1);
  entries_.pop_back();
  if (e.minRef >= index) record(e.key);
  bool completed = lowest_ < e.agendaMark;
  if (e.taskKey && !completed && !e.contDependent) {
    if (e.minRef >= index)
      record(e.taskKey);
    else if (tainted_ && e.minRef >= 0)
      record(e.taskKey ^ kTaintedSalt);
  }
  lowest_ = std::min(lowest_, e.lowestBefore);
  if (!entries_.empty()) {
    entries_.back().minRef = std::min(entries_.back().minRef, e.minRef);
    entries_.back().contDependent |= e.contDependent;
  }
}

inline void FailureMemory::record(uint64_t key) {
  if (++failureCount_ * 2 > failures_.size() && failures_.size() < failuresMax_) {
    std::vector<uint64_t> old(failures_.size() * 2, 0);
    old.swap(failures_);
    failureCount_ = 1;
    for (uint64_t k : old)
      if (k) place(k), ++failureCount_;
  }
  place(key);
}

}  // namespace hatp::engine
