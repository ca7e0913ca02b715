#pragma once
// What the domain says about knowledge: whose beliefs are tracked, who observes what, which
// actions communicate, and the agents' initial beliefs. Compiled from the `observability` and
// `beliefs` blocks of a domain (docs/beliefs.md), which the planner's parser keeps as raw
// extension blocks; immutable once built and shareable between searches.
#include <memory>
#include <vector>

#include "hatp/model.hpp"

namespace hatp::beliefs {

// The value of a fact an agent does not know. Atom attributes hold it in a belief state; a set
// attribute whose content is unknown holds it as an element (it sorts before every entity).
constexpr Value kUnknown = kNull + 1;

// `observable Type.attr if pred;` / `inferable Type.attr if pred;`
struct ObservationRule {
  AttrId attr = kNone;
  TypeId type = kNone;         // only entities of this type (the Type in `Type.attr`)
  uint32_t predicate = kNone;  // function (Agent, Type) -> bool, kNone: always
  SourceLoc loc;
};

// `inform Action { Type.attr; ... };`: Action(speaker, listener, subject) tells the listener
// the speaker's beliefs on these attributes of the subject.
struct InformSpec {
  uint32_t action = kNone;
  std::vector<AttrId> attrs;                        // sorted
  uint32_t speaker = 0, listener = 1, subject = 2;  // parameter positions
  SourceLoc loc;
};

// One statement of a `beliefs` block: an agent's initial belief about one fact.
struct InitialFact {
  uint32_t agent = 0;  // index in BeliefModel::agents
  AttrId attr = kNone;
  EntityId entity = kNone;
  enum Kind : uint8_t { Assign, Add, Remove, Unknown } kind = Assign;
  Value value = kNull;          // Assign (atoms), Add, Remove
  std::vector<Value> elements;  // Assign (sets): the whole set, sorted
  SourceLoc loc;
};

struct BeliefModel {
  const Model* model = nullptr;
  bool declared = false;            // the domain has an observability block
  std::vector<EntityId> agents;     // tracked agents, in declaration order (at most 64)
  std::vector<int32_t> agentIndex;  // per entity: index in `agents`, or -1
  uint32_t copresence = kNone;      // function (Agent, Agent) -> bool, kNone: everyone
  std::vector<ObservationRule> observable, inferable;
  std::vector<std::vector<uint32_t>> observableByAttr;  // attr -> indices in `observable`
  std::vector<InformSpec> informs;
  std::vector<int32_t> informByAction;  // action -> index in `informs`, or -1
  std::vector<InitialFact> initial;     // in file order
  std::vector<Diagnostic> warnings;

  int32_t tracked(Value entity) const {
    return entity >= 0 && static_cast<size_t>(entity) < agentIndex.size()
               ? agentIndex[static_cast<size_t>(entity)]
               : -1;
  }
};

// Compiles the model's `observability` and `beliefs` blocks. A model without them gives a
// BeliefModel with declared == false (nothing is tracked). Throws DiagnosticError with every
// error found, each naming file:line:column.
std::shared_ptr<const BeliefModel> compileBeliefModel(const Model& model);

}  // namespace hatp::beliefs
