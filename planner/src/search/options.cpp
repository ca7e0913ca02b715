#include "hatp/search.hpp"

namespace hatp {

SearchTechniques SearchTechniques::hddlProfile() {
  SearchTechniques t;
  t.loopCheck = true;
  t.pruneRepeatedAncestors = true;
  t.failureCacheEntries = 1u << 22;
  t.pruneFailedTasks = true;
  t.restartNodes = 0;
  t.pruneUnreachableGoal = true;
  t.indexedBindings = true;
  t.deferBindings = true;
  t.tailCallsNest = false;
  // Mode First: no incumbent to prune against, and duplicate detection is off there.
  t.remainingCostBound = false;
  t.duplicateDetection = false;  // Towers' plans nest one tail call per move (pfile_18: 262143)
  return t;
}

}  // namespace hatp
