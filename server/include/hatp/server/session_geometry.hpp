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
//   else (plan validation after updates, `geometric: false` jobs) they answer symbolically: the
//   can* predicates true, pathLength the straight-line distance between the two locations.
// - The adapter and the world are not thread-safe: one search at a time per session
//   (trySearch); a job that finds the session's geometry busy is parked and resumed when the
//   running search ends, so it does not hold a worker that jobs of other sessions could use.
// - Scene changes of updates and the geometric effects of actions the execution layer reports
//   succeeded are applied to the world in order, at once when no search runs, otherwise as
//   soon as the running search ends (the search keeps the world it started with).
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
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

  // A geometric search: holds the session's geometry until destroyed (then applies the
  // changes that came meanwhile and resumes the next parked job). Create and destroy it on the
  // thread that searches.
  class Search {
   public:
    ~Search();
    Search(const Search&) = delete;
    Search& operator=(const Search&) = delete;
    PlanningExtension* extension();

   private:
    friend class SessionGeometry;
    struct State;
    explicit Search(std::unique_ptr<State> state);
    std::unique_ptr<State> state_;
  };
  // Null when another search of this session runs: `resume` is kept and called (on that
  // search's thread, after it ended) so that the caller queues its job again.
  std::unique_ptr<Search> trySearch(const GeometryOptions& options, std::function<void()> resume);

  // The `scene` array of an update: [{"object": name, "pose": pose3}, {"agent": name, "base":
  // pose2, "joints": {joint: value}}]. Checked at once: throws gtp::SceneError with the path
  // under the array ("/2/pose/xyz"). Returns {"applied": n} or {"deferred": n}.
  nlohmann::json applyScene(const nlohmann::json& changes);
  // An action the execution layer reports succeeded: its geometric effect (the plan action's
  // attachment tells which alternative the plan chose). Returns null when the action has no
  // geometric effect, else {"applied": true} / {"applied": false, "reason"} / {"deferred": true}.
  nlohmann::json applyExecuted(const Model& model, uint32_t action, const std::vector<Value>& args,
                               const nlohmann::json& planAction);
  // The changes made since mark() are undone (an update whose journal write failed).
  size_t mark();
  void rollback(size_t mark);

  // The current geometric state: agents' bases and what they hold, object and furniture poses.
  nlohmann::json stateJson();

  struct Core;

 private:
  std::shared_ptr<Core> core_;
};

}  // namespace hatp::server
