#pragma once
// Generators of growing HATP problems for the benchmark: Dock-Worker Robots with n containers,
// m robots and k locations, and the clean-table domain with many objects.
// Each generator returns the domain text (the example domain, unchanged), a problem (state)
// file and the goal, as `hatp plan DOMAIN -s PROBLEM -g GOAL` would read them.
#include <optional>
#include <string>

namespace hatp::bench {

struct GeneratedProblem {
  std::string family;      // "dwr", "dwr-ring", "cleantable"
  std::string name;        // file-name friendly, e.g. "dwr_n4_m2_k5"
  std::string params;      // e.g. "n=4 m=2 k=5"
  std::string domainName;  // e.g. "examples/dwr/dwr.hatp"
  std::string domainText;
  std::string problemText;  // the body of a factdatabase block
  std::string goal;
  // Closed-form costs, when the instance is simple enough to know them without searching
  // (used to check the planner's answers).
  std::optional<double> expectedOptimalCost;
  std::optional<double> expectedFirstCost;
  std::optional<double> upperBoundCost;  // the cost of some plan known to exist
};

enum class Topology { Chain, Ring };

// Dock-Worker Robots (examples/dwr/dwr.hatp, methods and actions unchanged).
// - k dock locations L1..Lk in a chain (Li adjacent to Li+1) or a ring (Lk also adjacent to
//   L1); Li.pos = 3*(i-1) as in the example; one crane Ki and two piles Pi1, Pi2 per location.
// - m robots: R1 at L1 (as in the example); R2..Rm each in a garage Gj, a dead-end location
//   (no crane, no pile) next to a dock location, the garages spread along the dock. Parked
//   robots block no dock location, so R1 alone can always do everything: a plan exists.
// - The first ceil(k/2) locations are sources: container Ci (i = 1..n) is stacked on source
//   pile number (i-1) mod (2 * sources), so piles hold stacks once n exceeds the number of
//   source piles. The other locations are targets: Ci goes to target pile (i-1) mod
//   (2 * targets).
// - Goal: one Transport(Ci, target) per container, top of the stacks first (a container
//   can only be taken from the top of its pile).
// (n, m, k) = (2, 1, 2) is exactly examples/dwr/problem.hatp with its goal.
GeneratedProblem generateDwr(int n, int m, int k, Topology topology = Topology::Chain);

// Clean the table (examples/cleantable/cleantable.hatp, unchanged): PR2 (a Robot) and HUMAN1
// (a Human) around TABLE1 with n objects, BIN1 (both reach it) and SHELF1 (only the human
// reaches it). Objects cycle through five kinds, in this order:
//   a cup only the robot reaches, a cup only the human reaches, a book only the robot
//   reaches (it needs both agents: handover or put-down), a cup both reach, a book both
//   reach.
// n = 3 is exactly examples/cleantable/problem.hatp (CUP1, CUP2, BOOK1). Goal:
// CleanTable(TABLE1).
GeneratedProblem generateCleanTable(int n);

}  // namespace hatp::bench
