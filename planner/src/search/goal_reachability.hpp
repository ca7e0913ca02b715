#pragma once
// SearchOptions::pruneUnreachableGoal: when the last goal task is an action (HDDL's state
// goal, `__goal`), prunes a compound task when the ground conjuncts of that action's
// precondition cannot all hold at the end, by a relaxed test (deletes and order ignored, then
// the network's order) over the actions the remaining task network can still reach. Sound: it
// removes no plan. Its verdict depends on the remaining network (the continuation). Off with a
// judge or hooks (they may insert actions).
#include <cstdint>
#include <vector>

#include "hatp/eval.hpp"
#include "hatp/model.hpp"
#include "stacks.hpp"
#include "verdict.hpp"

namespace hatp::engine {

class GoalReachability {
 public:
  struct Stats {
    uint64_t prunes = 0;  // SearchStats::goalPrunes
  };

  GoalReachability(const Model& model, const Goal& goal, const std::vector<Agenda>& agenda,
                   const std::vector<Value>& values, const std::vector<StepRec>& steps,
                   Evaluator& eval)
      : m_(model), goal_(goal), agenda_(agenda), values_(values), steps_(steps), eval_(eval) {}
  // Finds the literals and their achievers; leaves the test off when there is nothing to test.
  void prepare();
  bool on() const { return on_; }
  // Task `compound` (arguments at `args` in values) about to be expanded, continuation `cont`.
  Verdict check(uint32_t compound, uint32_t args, uint32_t argc, uint32_t cont) {
    if (!reachable(compound, args, argc, cont)) {
      ++stats_.prunes;
      return Verdict::pruneOnContinuation();
    }
    // A test that has never pruned in its first kTestsBeforeGivingUp expansions is dropped
    // (Hiking, Multiarm: the goal's literals are made by the methods' own variables, so every
    // task may make them); skipping it prunes nothing, so this stays sound.
    if (++tests_ == kTestsBeforeGivingUp && stats_.prunes == 0) on_ = false;
    return Verdict::keep();
  }
  // The agenda was cut back to `size` entries.
  void truncate(size_t size) {
    if (known_ > size) known_ = size;
  }
  const Stats& stats() const { return stats_; }

 private:
  // Per agenda entry (immutable): the achievers and the keyed literals its remaining network
  // may run and add, computed on demand; cut back with the agenda.
  struct Memo {
    uint64_t reach = 0, prod = 0;
    bool reachKnown = false, prodKnown = false;
  };

  // SearchOptions::pruneUnreachableGoal. The literals are ground conjuncts (no variable,
  // quantifier or call) of the last goal task's precondition, then, transitively, of the
  // preconditions of their achievers: the actions that write an attribute a literal reads. At
  // most 64 literals and 64 achievers (more achievers: off; more literals: the extra ones are
  // left out, which only weakens the test).
  struct Achiever {
    uint64_t pre = 0, eff = 0;  // literals it needs (ground conjuncts), literals it may make true
  };

  // Ground: no Var, Exist, Forall or Call; `attrs` gets the attributes it reads.
  bool groundAttrs(uint32_t e, std::vector<AttrId>& attrs, int depth = 0) const;

  bool sameExpr(uint32_t x, uint32_t y, int depth = 0) const;

  // The ground conjuncts of a precondition, as literal indices (added when new and room is left).
  uint64_t groundConjuncts(uint32_t pre);

  // ---- argument-aware producers (keyed literals)
  // A literal is keyed when it is a bool atom `o.p` or `!o.p`, or a set membership `v >> o.p`
  // or `!(v >> o.p)`, o and v constants: only an assignment of p on o (true or false), or an
  // add or a remove of v in o.p, can make it true. Each action and compound task gets, to a
  // fixpoint over the methods, the effect patterns it may run, their object and element as one
  // of its parameters, a constant or any value (a method's own variables, a quantified
  // variable, a computed argument); at a prune they are instantiated with the ground tasks'
  // arguments.
  enum class LitKind : uint8_t { AtomTrue, AtomFalse, SetIn, SetOut, None };

  struct KeyedLit {
    LitKind kind = LitKind::None;
    AttrId attr = kNone;
    Value obj = kNull, val = kNull;
  };

  struct ArgSpec {
    enum Kind : uint8_t { Any, Param, Const } kind = Any;
    Value v = 0;  // Param: the index; Const: the value
    bool covers(const ArgSpec& o) const { return kind == Any || (kind == o.kind && v == o.v); }
  };

  struct EffPattern {
    LitKind kind;
    AttrId attr;
    ArgSpec obj, val;  // val: sets only
  };

  // A keyed literal a ground task may add when its arguments fit: argument objParam is the
  // literal's object (-1: no condition), argument valParam its element.
  struct ProdMatch {
    uint32_t lit;
    int32_t objParam, valParam;
  };

  static KeyedLit keyedLit(const Model& m, uint32_t e);

  // An argument expression as a pattern argument: a variable below `params` is a parameter.
  ArgSpec argSpec(uint32_t e, uint32_t params) const;

  // Adds p unless a pattern already there covers it; past 256 patterns, p's attribute with
  // any arguments instead. True when the list grew.
  static bool addPattern(std::vector<EffPattern>& list, EffPattern p);

  // The patterns of the effects [begin, end) of action `a` on the attributes in `relevant`.
  void effectPatterns(const ActionSchema& a, uint32_t begin, uint32_t end,
                      const std::vector<char>& relevant, std::vector<EffPattern>& out,
                      int depth = 0) const;

  // Sets keyed_, the patterns of every action and compound task and their matches against the
  // keyed literals (refs: actions, then compound tasks).
  void prepareKeyed();

  // Whether ground task `ref` may add keyed literal l.
  template <class ArgAt>
  bool producesLit(size_t ref, const KeyedLit& l, ArgAt argAt) const;

  // The keyed goal conjuncts past the 64 literals, false now: each needs a remaining ground task
  // that may add it. Those a goal task at or after the root's next one may add pass at once
  // (overflow_ is sorted by the last goal task that may add them); for the others, the task
  // and the bodies of the continuation above the root are searched.
  bool overflowReachable(uint32_t compound, uint32_t args, uint32_t argc, uint32_t cont);

  // The keyed literals ground task `ref` may add; argAt(k) is its argument k (kNull: unknown).
  template <class ArgAt>
  uint64_t groundProd(size_t ref, ArgAt argAt) const;

  // Subtask t of the body of agenda entry a, its arguments from the entry's frame (a variable
  // or a constant; another expression, evaluated when the task starts: unknown).
  uint64_t subtaskProd(const Agenda& a, const TaskRef& t) const;

  // The keyed literals the remaining network from agenda entry i may add. Memoised.
  uint64_t agendaProd(uint32_t i);

  uint64_t refReach(bool primitive, uint32_t id) const;

  // The achievers the remaining network from agenda entry i may run. Memoised.
  uint64_t agendaReach(uint32_t i);

  // The union of `ofTask` over the subtasks still to run from agenda entry i on, the root's
  // remaining goal tasks read from `root`; memoised per entry in memo_ (immutable entries:
  // computed once each, from the first known one on).
  template <class OfTask>
  uint64_t agendaUnion(uint32_t i, uint64_t Memo::*memo, bool Memo::*known,
                       const std::vector<uint64_t>& root, OfTask ofTask);

  // Whether the goal literals can all hold after the compound task (achievers `first`) and the
  // network from agenda entry `cont`: first with the achievers of both in any order (deletes
  // not counted), then, when that passes, in the network's order: the literals the next
  // subtask's achievers may add from those that hold after the previous ones (the first 64
  // subtasks one by one, the rest together). Both relax the real runs: a failure is a proof.
  // Before them, the keyed literals (argument-aware): one false now that neither the task (its
  // arguments `args`) nor the network may add fails at once, and the closures add only keyed
  // literals that some remaining ground task may add.
  bool reachable(uint32_t compound, uint32_t args, uint32_t argc, uint32_t cont);

  // The literals that may hold once the achievers in `reach` have run, in any order, from
  // `holds` (deletes not counted); they add only literals in `allow`.
  uint64_t closure(uint64_t holds, uint64_t reach, uint64_t allow) const;

  const Model& m_;
  const Goal& goal_;
  const std::vector<Agenda>& agenda_;
  const std::vector<Value>& values_;
  const std::vector<StepRec>& steps_;
  Evaluator& eval_;
  bool on_ = false;
  static constexpr uint64_t kTestsBeforeGivingUp = uint64_t(1) << 18;
  uint64_t tests_ = 0;
  uint64_t goalLits_ = 0;          // the literals the last goal task needs
  std::vector<uint32_t> litExpr_;  // literal -> ground expression
  std::vector<std::vector<AttrId>> litAttrs_;
  std::vector<Achiever> achievers_;
  std::vector<int> achieverOf_;                     // action -> achiever index, -1: none
  std::vector<uint64_t> taskReach_;                 // compound -> achievers it may run
  std::vector<uint64_t> rootReach_;                 // goal tasks from i on -> achievers
  bool keyedOn_ = false;                            // some goal literal is keyed
  uint64_t keyedMask_ = 0;                          // the keyed literals
  std::vector<KeyedLit> keyed_;                     // literal -> its key (None: not keyed)
  std::vector<uint64_t> prodAlways_;                // ref -> keyed literals, any arguments
  std::vector<std::vector<ProdMatch>> prodMatch_;   // ref -> literals its arguments decide
  std::vector<std::vector<EffPattern>> keyedPats_;  // ref -> effect patterns
  struct OverflowLit {
    KeyedLit lit;
    uint32_t expr;
    int64_t lastRoot;        // the last goal task that may add it, -1: none
    bool permanent = false;  // no action may delete it
  };
  size_t permanent_ = 0, permSeen_ = 0;  // overflow_: literals nothing deletes, seen true
  uint32_t permAt_ = 0, permSerial_ = 0;
  uint64_t overflowTests_ = 0, overflowPrunes_ = 0;  // literals tested, prunes
  std::vector<OverflowLit> overflow_;                // keyed goal conjuncts past the 64 literals
  std::vector<uint64_t> rootProd_;                   // goal tasks from i on -> keyed literals
  std::vector<Memo> memo_;  // entries from known_ on are stale, cleared before use
  size_t known_ = 0;
  std::vector<uint32_t> chain_;
  Stats stats_;
};

}  // namespace hatp::engine
