#pragma once
// A session's geometry (docs/gtp.md, "Through the server"; docs/api.md): the GTP world built
// from the session's `scene` and the planner adapter on it.
//
// - Construction: the scene JSON inline (schemas/scene.schema.json). File names in it (URDF,
//   OctoMap) must be relative, without "..": they are looked up in $HATP_GTP_MODEL_PATH, then in
//   the server's gtp/models; absolute names and escapes are rejected (SceneError, its path).
// - The geometric predicates are registered into the session's copy of the service's function
//   registry before its model is compiled. They answer geometrically only inside a geometric
//   search of this session (a plan job with the option `geometric` true, the default); anywhere
//   else they answer symbolically: the can* predicates true, pathLength the straight-line
//   distance between the two locations; in the replay that validates the current plan after
//   updates, from that plan's stored solutions (useStoredAnswers).
// - Occupancy updates are checked at once and applied at commit(), after the journal write.
// - Live checks: the plans' stored solutions (Search::keep) are re-checked where the scene or
//   the occupancy changed (recheck).
// - The adapter and the world are not thread-safe: one search at a time per session
//   (trySearch); a job that finds the session's geometry busy is parked and resumed when the
//   running search ends, so it does not hold a worker that jobs of other sessions could use.
// - Scene changes of updates and the geometric effects of actions the execution layer reports
//   succeeded are applied to the world in order, at once when no search runs, otherwise as
//   soon as the running search ends (the search keeps the world it started with).
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "hatp/functions.hpp"
#include "hatp/model.hpp"
#include "hatp/planning.hpp"

namespace hatp::server {

// The plan options about geometry: `geometric` (default true), `geometric_strategy` (1 or 2,
// default 2), `alternatives` (geometric instances tried per action, default 3).
struct GeometryOptions {
  bool enabled = true;
  int strategy = 2;
  uint32_t alternatives = 3;
  static GeometryOptions from(const nlohmann::json& planOptions);
};

class SessionGeometry {
 public:
  // Throws gtp::SceneError: its path() is a JSON pointer into the scene ("/agents/0/urdf").
  explicit SessionGeometry(const nlohmann::json& scene);
  ~SessionGeometry();
  SessionGeometry(const SessionGeometry&) = delete;
  SessionGeometry& operator=(const SessionGeometry&) = delete;

  // Adds canNavigate, canPick... to `registry` (replacing functions of the same names).
  void registerFunctions(FunctionRegistry& registry);
  // The same predicates, symbolic (can* true, pathLength 0), where `registry` has no function
  // of their names: domains that call them compile without a scene, and plan symbolically.
  static void addSymbolicFunctions(FunctionRegistry& registry);
  // After the model is compiled with them. Throws std::invalid_argument naming the action when
  // one calls two predicates that move the world.
  void bind(const Model& model);

  // An action started in the world and not reported done yet (of the current plan or of one
  // it replaced): a replan starts where it will have brought the world, and re-checks assume
  // its effect, as the symbolic ones do (Service::assumeRunning). `planAction` is the plan's
  // action (its attachments tell which geometric alternative the plan chose).
  struct Running {
    const Model* model = nullptr;
    uint32_t action = 0;
    std::vector<Value> args;  // the action's parameters
    nlohmann::json planAction;
  };

  // A geometric search: holds the session's geometry until destroyed (then applies the
  // changes that came meanwhile and resumes the next parked job). Create and destroy it on the
  // thread that searches.
  class Search {
   public:
    ~Search();
    Search(const Search&) = delete;
    Search& operator=(const Search&) = delete;
    PlanningExtension* extension();
    // After the search found `plan` (the job `planId`): its stored geometric solutions (base
    // paths, arm motions, grasps, placements, hand-overs) with their swept volumes, kept for
    // recheck() and for the replay's answers (useStoredAnswers).
    void keep(const std::string& planId, const Plan& plan);

   private:
    friend class SessionGeometry;
    struct State;
    explicit Search(std::unique_ptr<State> state);
    std::unique_ptr<State> state_;
  };
  // Null when another search of this session runs: `resume` is kept and called (on that
  // search's thread, after it ended) so that the caller queues its job again.
  // The search starts from the world with the effects of `running` applied.
  std::unique_ptr<Search> trySearch(const GeometryOptions& options, std::function<void()> resume,
                                    const std::vector<Running>& running = {});

  // The live geometric check: the stored solutions of plan `planId` (kept by Search::keep)
  // whose swept volume meets what changed since that plan was last checked (scene and
  // occupancy updates; at first, what changed while it was planned), re-checked in the world
  // as it is now with the effects of `running` assumed, skipping the actions `done`. Null when
  // nothing is broken, nothing changed, the plan has no stored solutions (planned without
  // geometry, or before a restart) or a search holds the world (then the changes are checked
  // next time). The replay's answers for the plan follow the report (useStoredAnswers).
  struct Broken {
    size_t action = 0;      // index in the plan
    std::string reason;     // "canNavigate(R1, WA, L3): base path at (...) is in collision ..."
    nlohmann::json report;  // RecheckReport::toJson: the steps checked, broken, obstacles
  };
  std::optional<Broken> recheck(const std::string& planId, const std::vector<bool>& done,
                                const std::vector<Running>& running);
  // While the current plan of a session is replayed after updates (the gate closed), its
  // can... predicates answer from the plan's stored solutions (false for one the last
  // re-check found broken) instead of true; a plan without stored solutions stays symbolic.
  void useStoredAnswers(const std::string& planId);

  // The `scene` array of an update: [{"object": name, "pose": pose3}, {"agent": name, "base":
  // pose2, "joints": {joint: value}}]. Checked at once: throws gtp::SceneError with the path
  // under the array ("/2/pose/xyz"). Returns {"applied": n} or {"deferred": n}.
  nlohmann::json applyScene(const nlohmann::json& changes);
  // An action the execution layer reports succeeded: its geometric effect (the plan action's
  // attachment tells which alternative the plan chose). Returns null when the action has no
  // geometric effect, else {"applied": true} / {"applied": false, "reason"} / {"deferred": true}.
  nlohmann::json applyExecuted(const Model& model, uint32_t action, const std::vector<Value>& args,
                               const nlohmann::json& planAction);
  // The `occupancy` array of an update (docs/api.md): point clouds seen from a sensor origin
  // ({"type": "cloud", "origin": [x, y, z], "points": base64 little-endian float32 x, y, z,
  // "max_range": m}), occupied or free boxes ({"type": "occupied" | "free", "min", "max"}) and
  // forgotten regions ({"type": "clear", "min", "max"}). Everything is decoded and checked
  // first: throws gtp::SceneError with the path under the array ("/0/points", "/1/max") and
  // nothing is queued. The items are applied at the next commit() (after the update is
  // journaled: the octree has no cheap undo), in order with the scene changes. Returns
  // {"points": n, "boxes": m}.
  nlohmann::json applyOccupancy(const nlohmann::json& items);
  // The changes made since mark() are undone (an update whose journal write failed);
  // occupancy items not yet committed are dropped.
  size_t mark();
  void rollback(size_t mark);
  // The update is journaled: occupancy items queued by applyOccupancy are applied (now, or
  // when the running search ends).
  void commit();

  // The occupancy map as an OctoMap stream (log-odds kept), for a session snapshot, and back:
  // restoreOccupancy replaces the map's contents (throws std::runtime_error on a bad stream).
  std::string occupancySnapshot();
  void restoreOccupancy(const std::string& bytes);
  // The occupied voxels: {"resolution", "version", "occupied": leaves, "voxels": [[x, y, z,
  // size], ...] (the octree's leaves, pruned ones bigger)} and with `keys` the occupied set at
  // the finest resolution as sorted OctoMap keys [[i, j, k], ...] (what two maps that hold the
  // same obstacles agree on, whatever their tree's structure).
  nlohmann::json occupancyJson(bool keys);

  // The current geometric state: agents' bases and what they hold, object and furniture poses.
  nlohmann::json stateJson();

  struct Core;

 private:
  std::shared_ptr<Core> core_;
};

}  // namespace hatp::server
