#pragma once
// The GTP inside the HATP search: evaluable predicates, the geometric state along the plan, the
// paper's two combined backtracking strategies, and a cache of geometric queries.
//
// Predicates (registered into a hatp::FunctionRegistry before the domain is compiled; the
// arguments are entities named as in the scene):
//   canNavigate(R, From, To)   base path of R from where it stands to location To
//   canPick(R, C)              grasp, IK and arm motions
//   canPlace(R, C, S)          stable placement on support S (or on a piece of furniture's
//                              support), IK and arm motions
//   canGive(R, C, H)           hand-over pose reachable by both, both arm motions
//   canShow(R, C, H)           R holds C up where H sees it
//   canMakeAccessible(R, C, H) / canMakeAccessible(R, C, S, H)  placement H can grasp
//   canSee(H, C)               ray casts from H's eye (Bullet and the occupancy map)
//   canReach(A, C)             A can grasp C from where it stands (IK only)
//   pathLength(R, From, To)    the length of canNavigate's path in m (a number, for costs)
// A true answer attaches what was computed to the action (plan JSON: actions[i].attachments).
// When an action whose precondition called one of the first six is applied, the adapter (an
// ActionHook) applies that solution to the world: R's base after canNavigate, the object in R's
// hand after canPick, on the support after canPlace, in H's hand after canGive. The change is
// pushed on the planner's trail (State::pushUndo) and undone exactly on backtracking. An action
// may call at most one of these six.
//
// Strategies (AdapterOptions::strategy):
//  1. On a geometric failure the GTP first backtracks over the geometric choices of the actions
//     already in the plan (other grasps, placements, hand-over poses, goal poses in regions; up
//     to `alternatives` each, `backtrackBudget` task evaluations per failure), replaying the
//     later ones, while the symbolic plan is kept; only if that fails does the predicate answer
//     false.
//  2. The predicate fails at once; the planner backtracks, and an action whose predicates
//     offered more instances is retried with the next one (SearchOptions::maxAlternatives =
//     `alternatives`) before other actions are tried.
//
// Caching: a query (predicate, arguments, alternative) is answered from the cache when what it
// depends on is as it was: the agents and objects it names, every other agent and object whose
// bounds meet the region it works in (the named agents' reach and footprint, the viewer's line
// of sight; everything for canNavigate and pathLength), and the occupancy map's version.
//
// Not thread-safe: one search at a time per adapter (and per GeometricWorld).
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <unordered_map>
#include <vector>

#include "hatp/functions.hpp"
#include "hatp/gtp/manipulation.hpp"
#include "hatp/gtp/recheck.hpp"
#include "hatp/gtp/world.hpp"
#include "hatp/model.hpp"
#include "hatp/planning.hpp"
#include "hatp/search.hpp"
#include "hatp/state.hpp"

namespace hatp::gtp {

enum class Predicate : uint8_t {
  Navigate,
  Pick,
  Place,
  Give,
  Show,
  MakeAccessible,
  See,
  Reach,
  PathLength,  // pathLength(R, From, To): m of canNavigate's path (a number, for costs)
  Count
};
const char* predicateName(Predicate p);
// The predicates that change the world when their action is applied.
bool movesWorld(Predicate p);

struct AdapterOptions {
  int strategy = 2;               // 1 or 2 (see above)
  uint32_t alternatives = 3;      // geometric instances tried per action (k)
  uint32_t backtrackBudget = 64;  // strategy 1: task evaluations per failure
  bool cache = true;
  // Seeds, limits, planMotions... Planning asks many questions, most of them answered quickly
  // or not at all: single queries get shorter time limits than the tasks' defaults.
  TaskOptions task = [] {
    TaskOptions t;
    t.navigate.timeLimit = 0.5;
    t.motion.timeLimit = 0.25;
    return t;
  }();
};

struct AdapterStats {
  uint64_t calls = 0;      // predicate calls by the search
  uint64_t cacheHits = 0;  // answered from the cache
  uint64_t computed = 0;   // geometric task evaluations (each candidate search)
  uint64_t failures = 0;   // false answers
  uint64_t applied = 0;    // geometric effects applied by the hook
  uint64_t undone = 0;     // ... and undone on backtracking
  uint64_t repairs = 0;    // strategy 1: failures repaired by re-choosing earlier actions
  uint64_t repairAttempts = 0;
  uint64_t rechosen = 0;       // strategy 1: earlier actions given another instance
  double geometrySeconds = 0;  // in geometric tasks
  nlohmann::json toJson() const;
};

// The solution of one query, shared by the cache and the plan's attachments.
struct GeometricSolution {
  Predicate predicate = Predicate::Pick;
  std::vector<std::string> args;
  uint32_t alternative = 0;
  TaskResult task;
  nlohmann::json details;  // canSee: the visibility result
};

class PlannerAdapter : public hatp::ActionHook,
                       public hatp::Undoable,
                       public hatp::PlanningExtension {
 public:
  explicit PlannerAdapter(std::shared_ptr<GeometricWorld> world, AdapterOptions options = {});
  ~PlannerAdapter() override;
  PlannerAdapter(const PlannerAdapter&) = delete;
  PlannerAdapter& operator=(const PlannerAdapter&) = delete;

  // Adds the predicates (names above) to the registry; they refer to this adapter, which must
  // outlive the models compiled with them.
  void registerFunctions(hatp::FunctionRegistry& registry) override;

  // Maps the model's entities to the scene and finds the actions' geometric calls; done by the
  // first call too. Throws std::invalid_argument naming the action when one calls two
  // predicates that move the world.
  void bind(const hatp::Model& model) override;

  // Before a search from `initial`: adds the hook, sets maxAlternatives for the strategy and
  // keeps the geometric solutions of each plan the search reports. The world must not change
  // until finish().
  void prepare(hatp::SearchOptions& options);
  // After the search: the plan's attachments become the geometric solutions of its actions as
  // finally chosen (strategy 1 may have changed earlier ones after they were attached).
  void finish(hatp::SearchResult& result);
  // The same for the plan's JSON (resultToJson's object): actions[i].attachments, and
  // "geometry": the strategy and the statistics.
  void annotate(const hatp::SearchResult& result, nlohmann::json& out) override;
  // The geometric solutions of the plan finish() attached (the plan last reported by this
  // adapter's search; empty when it has none), in plan order with their swept volumes and
  // anchors computed in the world as it is now (call it right after the search, while the world
  // is the one the plan starts from). recheckPlan (recheck.hpp) re-checks them after updates.
  StoredPlan storedPlan(const hatp::Plan& plan);
  // PlanningExtension (hatp::planForTeam): bind to the state's model, then prepare.
  void prepare(hatp::SearchOptions& options, const hatp::State& initial) override;

  // ActionHook and Undoable.
  bool afterApply(const hatp::StepView& step, hatp::State& state) override;
  void undo(uint64_t token) override;

  // Called by the registered functions.
  hatp::FunctionResult evaluate(Predicate predicate, const hatp::FunctionCall& call);
  // While `geometric` returns false (set by an owner whose model is also evaluated outside the
  // adapter's searches, e.g. on other threads), the predicates answer symbolically and touch
  // nothing: can* true, pathLength the straight-line distance between the two locations.
  void setGate(std::function<bool()> geometric) { gate_ = std::move(geometric); }
  // What the symbolic answers (gate closed) say of the queries a stored plan has solutions for:
  // true for a stored solution that `report` (recheckPlan's, if given) does not list as broken,
  // false for a broken one (pathLength: its base path's length); other queries stay symbolic.
  // So the replay that checks the current plan after updates sees the plan's geometry. Safe to
  // call while other threads evaluate with the gate closed; clearStoredAnswers() forgets them.
  void setStoredAnswers(const StoredPlan& plan, const RecheckReport* report = nullptr);
  void clearStoredAnswers();

  // Outside a search: an action the execution layer reports done (`args`: its parameters, as
  // model entity ids). What afterApply does, for good: the solution of its predicate that moves
  // the world (the plan's `alternative`, else the first), computed in the world as it is now,
  // is applied; nothing goes on a trail. "" when applied or when the action moves nothing;
  // otherwise why not ("canNavigate(R1, L1, WB): ...", the world unchanged).
  std::string applyExecuted(const hatp::Model& model, uint32_t action,
                            const std::vector<hatp::Value>& args, uint32_t alternative = 0);

  const AdapterStats& stats() const { return stats_; }
  // "canGive(R, book, H): ..." for the latest false answer (empty when none).
  const std::string& lastFailure() const { return lastFailure_; }
  void resetStats() { stats_ = {}; }
  void clearCache() { cache_.clear(); }
  size_t cacheSize() const { return cache_.size(); }
  AdapterOptions& options() { return options_; }
  GeometricWorld& world() { return *world_; }
  // The hash of the geometric state the next query sees.
  uint64_t stateHash() const;

 private:
  struct Query {
    Predicate predicate = Predicate::Pick;
    uint8_t argc = 0;
    int32_t args[4] = {-1, -1, -1, -1};  // model entity ids
    uint64_t state = 0;
    bool operator==(const Query& o) const;
  };
  struct QueryHash {
    size_t operator()(const Query& q) const;
  };
  struct Entry {
    std::vector<std::shared_ptr<const GeometricSolution>> solutions;
    int nextCandidate = 0;
    bool exhausted = false;
    std::string failure;
  };
  // A geometric call made for an applied action.
  struct CallRecord {
    Query query;
    uint32_t alternative = 0;
    std::shared_ptr<const GeometricSolution> solution;  // null: answered false
  };
  struct Applied {
    uint32_t action = 0;
    GeometricSnapshot before;
    uint64_t hashBefore = 0, hashAfter = 0;
    std::vector<CallRecord> calls;  // checks and at most one that moves the world
    int effect = -1;                // index in calls
  };
  struct ActionCall {
    Predicate predicate;
    std::vector<int32_t> params;  // per argument: action parameter index, or -2 - constant id
  };
  struct ActionInfo {
    std::vector<ActionCall> calls;
    bool geometric = false;
  };
  struct Recent {
    CallRecord call;
    uint64_t serial = 0;
  };

  const std::shared_ptr<const GeometricSolution>* solutionAt(const Query& q, uint32_t alternative,
                                                             std::string* failure);
  std::shared_ptr<GeometricSolution> compute(const Query& q, int firstCandidate);
  TaskResult runTask(const Query& q, const TaskOptions& o);  // the manipulation tasks
  std::shared_ptr<const GeometricSolution> repair(const Query& q);
  bool resolveFrom(size_t j, uint32_t minAlternative, size_t n, const Query& failing,
                   std::shared_ptr<const GeometricSolution>& out, uint32_t& budget);
  bool checksHold(Applied& rec);
  uint64_t worldHash() const;
  // The cache's key: the query with, instead of the whole state's hash, the hash of what its
  // answer depends on (dependencyHash), computed in the world as it is.
  Query cacheKey(const Query& q) const;
  uint64_t dependencyHash(const Query& q) const;
  std::string entityName(int32_t e) const;
  int scene(int32_t entity, char kind) const;  // 'a' agent, 'o' object, 'l' location, 's' support
  [[noreturn]] void badArgument(Predicate p, int32_t entity, const char* what) const;
  std::shared_ptr<const hatp::Attachment> attach(
      const std::shared_ptr<const GeometricSolution>& s) const;

  std::shared_ptr<GeometricWorld> world_;
  AdapterOptions options_;
  AdapterStats stats_;
  const hatp::Model* model_ = nullptr;
  std::vector<std::shared_ptr<const hatp::ExternalFunction>> functions_;
  std::vector<int> agentOf_, objectOf_, locationOf_, supportOf_;  // by model entity
  std::vector<ActionInfo> actions_;
  std::unordered_map<Query, Entry, QueryHash> cache_;
  std::vector<Applied> stack_;
  uint64_t baseHash_ = 0;
  std::vector<Recent> recent_;  // the latest calls, for the hook
  uint64_t serial_ = 0;
  uint32_t lastAlternative_ = 0;
  bool repairing_ = false;
  // The State the search runs on: calls on another State (the team analysis replaying the
  // plan) are answered from the solutions of the plan reported last.
  const hatp::State* searchState_ = nullptr;
  std::vector<std::pair<Query, std::shared_ptr<const GeometricSolution>>> replay_;
  std::string lastFailure_;
  // Per plan the search reported: the solutions of its geometric actions, in plan order.
  std::vector<std::vector<std::shared_ptr<const GeometricSolution>>> captured_;
  bool hasCapture_ = false;
  std::function<bool()> gate_;
  struct StoredAnswer {
    bool ok = true;
    double length = 0;
  };
  using StoredAnswers = std::unordered_map<std::string, StoredAnswer>;  // by label
  std::shared_ptr<const StoredAnswers> stored_;
  mutable std::mutex storedMutex_;
};

// An adapter on the world of a scene file (loadSceneFile's errors: SceneError with the JSON
// path, or ModelError).
std::unique_ptr<PlannerAdapter> loadPlannerAdapter(const std::string& sceneFile,
                                                   AdapterOptions options = {});

// hatp::search with the adapter prepared and finished around it.
hatp::SearchResult planWithGeometry(const hatp::Model& model, hatp::State& state,
                                    const hatp::Goal& goal, hatp::SearchOptions options,
                                    PlannerAdapter& adapter);

}  // namespace hatp::gtp
