#include "hatp/server/session_geometry.hpp"

#include <spdlog/spdlog.h>

#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <stdexcept>

#include "hatp/gtp/planner_adapter.hpp"
#include "hatp/gtp/scene.hpp"
#include "hatp/gtp/world.hpp"

namespace hatp::server {

using nlohmann::json;

GeometryOptions GeometryOptions::from(const json& o) {
  GeometryOptions g;
  if (!o.is_object()) return g;
  g.enabled = o.value("geometric", true);
  g.strategy = o.value("geometric_strategy", 2);
  g.alternatives = o.value("alternatives", 3u);
  return g;
}

namespace {

// A scene change or an executed action, applied to the world in order.
struct Op {
  bool executed = false;
  // Scene change.
  int agent = -1, object = -1;
  std::optional<gtp::Pose2> base;
  std::optional<Eigen::Isometry3d> pose;
  std::vector<std::pair<std::string, double>> joints;
  // Executed action.
  const Model* model = nullptr;
  uint32_t action = 0;
  std::vector<Value> args;
  uint32_t alternative = 0;
  std::string name;
  // The world before it (for rollback), once applied.
  bool applied = false;
  std::optional<gtp::GeometricSnapshot> before;
};

constexpr size_t kOpsKept = 64;  // applied changes remembered for rollback

bool movesWorld(const std::string& predicate) {
  for (int p = 0; p < int(gtp::Predicate::Count); ++p)
    if (predicate == gtp::predicateName(gtp::Predicate(p)))
      return gtp::movesWorld(gtp::Predicate(p));
  return false;
}

// A scene file name: relative, without "..".
void checkFileName(const json& scene, const json& name, const std::string& path) {
  (void)scene;
  if (!name.is_string()) return;  // parseScene reports it
  const std::filesystem::path p(name.get<std::string>());
  bool escapes = p.is_absolute() || p.has_root_path();
  for (const auto& part : p) escapes = escapes || part == "..";
  if (escapes)
    throw gtp::SceneError(path, "'" + name.get<std::string>() +
                                    "': the server reads scene files from its model "
                                    "directories only: give a relative name without '..' (or "
                                    "the URDF inline as 'urdf_text')");
}

gtp::SceneLoadOptions loadOptions() {
  gtp::SceneLoadOptions o;
  if (const char* env = std::getenv("HATP_GTP_MODEL_PATH"); env && *env)
    o.baseDir = env;
  else
    o.baseDir = HATP_SERVER_GTP_MODELS;
  return o;
}

json pose3Json(const Eigen::Isometry3d& t) {
  Eigen::Quaterniond q(t.linear());
  const auto& p = t.translation();
  return {{"xyz", {p.x(), p.y(), p.z()}}, {"quaternion", {q.x(), q.y(), q.z(), q.w()}}};
}

// Parses a pose through the scene parser, with the path of `at`.
template <class F>
auto parseWith(const json& mini, const std::string& prefix, const std::string& at, F get) {
  try {
    return get(gtp::parseScene(mini));
  } catch (const gtp::SceneError& e) {
    std::string p = e.path();
    if (p.rfind(prefix, 0) == 0) p = at + p.substr(prefix.size());
    throw gtp::SceneError(p, e.message());
  }
}

}  // namespace

struct SessionGeometry::Core {
  std::shared_ptr<gtp::GeometricWorld> world;
  std::unique_ptr<gtp::PlannerAdapter> adapter;

  std::mutex mutex;  // guards below; the world when !searching
  std::condition_variable idle;
  bool searching = false;
  std::deque<std::function<void()>> parked;
  std::deque<Op> ops;
  size_t opsBase = 0;  // index of ops.front()
  size_t next = 0;     // first op not yet applied (absolute index)
  uint64_t changesApplied = 0;
  json state;

  size_t end() const { return opsBase + ops.size(); }
  // Under `mutex`, no search running.
  void drain() {
    for (; next < end(); ++next) {
      Op& op = ops[next - opsBase];
      op.before = world->snapshot();
      op.applied = true;
      ++changesApplied;
      if (op.executed) {
        std::string why = adapter->applyExecuted(*op.model, op.action, op.args, op.alternative);
        if (!why.empty())
          spdlog::warn("geometry of executed action {}: not applied: {}", op.name, why);
        continue;
      }
      // The cache's key (the geometric state's hash) does not cover furniture: start afresh.
      adapter->clearCache();
      if (op.agent >= 0) {
        if (op.base) world->setBase(op.agent, *op.base);
        for (const auto& [joint, value] : op.joints) world->setJoint(op.agent, joint, value);
      } else if (op.object >= 0 && op.pose) {
        if (world->object(op.object).heldBy) world->detach(op.object);
        world->setObjectPose(op.object, *op.pose);
      }
    }
    while (ops.size() > kOpsKept && opsBase < next) {
      ops.pop_front();
      ++opsBase;
    }
    refresh();
  }
  void refresh() {
    json agents = json::object(), objects = json::object(), furniture = json::object();
    for (const auto& a : world->agents())
      agents[a.name] = {{"kind", a.kind},
                        {"base", {{"x", a.base.x}, {"y", a.base.y}, {"theta", a.base.theta}}},
                        {"holds", json::array()}};
    for (const auto& o : world->objects()) {
      json j = {{"pose", pose3Json(o.pose)}};
      if (!o.movable) {
        furniture[o.name] = j;
        continue;
      }
      j["held_by"] = nullptr;
      if (o.heldBy) {
        const auto& holder = world->agent(o.heldBy->agent);
        j["held_by"] = holder.name;
        agents[holder.name]["holds"].push_back(o.name);
      }
      objects[o.name] = j;
    }
    state = {{"name", world->name()},
             {"agents", agents},
             {"objects", objects},
             {"furniture", furniture},
             {"changes_applied", changesApplied}};
  }
};

namespace {

thread_local const SessionGeometry::Core* tlsActive = nullptr;

// A predicate of a session without a scene: can* true, pathLength 0.
class SymbolicFunction : public ExternalFunction {
 public:
  explicit SymbolicFunction(gtp::Predicate p) : predicate_(p) {}
  BaseKind resultKind() const override {
    return predicate_ == gtp::Predicate::PathLength ? BaseKind::Number : BaseKind::Bool;
  }
  FunctionResult call(const FunctionCall&) const override {
    FunctionResult r;
    r.number = predicate_ == gtp::Predicate::PathLength ? 0 : 1;
    return r;
  }

 private:
  gtp::Predicate predicate_;
};

}  // namespace

SessionGeometry::SessionGeometry(const json& scene) : core_(std::make_shared<Core>()) {
  if (scene.is_object()) {
    if (scene.contains("agents") && scene["agents"].is_array())
      for (size_t i = 0; i < scene["agents"].size(); ++i)
        if (scene["agents"][i].is_object() && scene["agents"][i].contains("urdf"))
          checkFileName(scene, scene["agents"][i]["urdf"],
                        "/agents/" + std::to_string(i) + "/urdf");
    if (scene.contains("occupancy") && scene["occupancy"].is_object() &&
        scene["occupancy"].contains("file"))
      checkFileName(scene, scene["occupancy"]["file"], "/occupancy/file");
  }
  core_->world = std::make_shared<gtp::GeometricWorld>(gtp::parseScene(scene, loadOptions()));
  core_->adapter = std::make_unique<gtp::PlannerAdapter>(core_->world);
  // Geometric only on the thread of this session's search.
  const Core* core = core_.get();
  core_->adapter->setGate([core] { return tlsActive == core; });
  core_->refresh();
}

SessionGeometry::~SessionGeometry() = default;

void SessionGeometry::registerFunctions(FunctionRegistry& registry) {
  core_->adapter->registerFunctions(registry);
}

void SessionGeometry::addSymbolicFunctions(FunctionRegistry& registry) {
  for (int p = 0; p < int(gtp::Predicate::Count); ++p) {
    const char* name = gtp::predicateName(gtp::Predicate(p));
    if (!registry.find(name))
      registry.add(name, std::make_shared<SymbolicFunction>(gtp::Predicate(p)));
  }
}

void SessionGeometry::bind(const Model& model) {
  std::lock_guard lock(core_->mutex);
  core_->adapter->bind(model);
}

struct SessionGeometry::Search::State {
  std::shared_ptr<Core> core;
  gtp::GeometricSnapshot start;
};

SessionGeometry::Search::Search(std::unique_ptr<State> state) : state_(std::move(state)) {}

SessionGeometry::Search::~Search() {
  Core& c = *state_->core;
  tlsActive = nullptr;
  // The search may end with its plan's geometry applied: back to where it started.
  c.world->restore(state_->start);
  std::function<void()> resume;
  {
    std::lock_guard lock(c.mutex);
    c.searching = false;
    c.drain();
    if (!c.parked.empty()) {
      resume = std::move(c.parked.front());
      c.parked.pop_front();
    }
  }
  c.idle.notify_all();
  if (resume) resume();
}

PlanningExtension* SessionGeometry::Search::extension() {
  return state_->core->adapter.get();
}

std::unique_ptr<SessionGeometry::Search> SessionGeometry::trySearch(const GeometryOptions& o,
                                                                    std::function<void()> resume) {
  Core& c = *core_;
  {
    std::lock_guard lock(c.mutex);
    if (c.searching) {
      c.parked.push_back(std::move(resume));
      return nullptr;
    }
    c.searching = true;
    c.drain();
  }
  auto st = std::make_unique<Search::State>();
  st->core = core_;
  st->start = c.world->snapshot();
  gtp::AdapterOptions& ao = c.adapter->options();
  ao.strategy = o.strategy == 1 ? 1 : 2;
  ao.alternatives = std::max<uint32_t>(1, o.alternatives);
  c.adapter->resetStats();
  tlsActive = core_.get();
  return std::unique_ptr<Search>(new Search(std::move(st)));
}

json SessionGeometry::applyScene(const json& changes) {
  Core& c = *core_;
  std::vector<Op> parsed;
  for (size_t i = 0; i < changes.size(); ++i) {
    const json& ch = changes[i];
    const std::string at = "/" + std::to_string(i);
    if (!ch.is_object()) throw gtp::SceneError(at, "expected an object");
    Op op;
    const bool isAgent = ch.contains("agent"), isObject = ch.contains("object");
    if (isAgent == isObject)
      throw gtp::SceneError(at,
                            "give either 'agent' (with 'base' and/or 'joints') or 'object' "
                            "(with 'pose')");
    for (auto it = ch.begin(); it != ch.end(); ++it) {
      const std::string& k = it.key();
      bool known =
          isAgent ? (k == "agent" || k == "base" || k == "joints") : (k == "object" || k == "pose");
      if (!known)
        throw gtp::SceneError(at + "/" + k, "unknown property '" + k + "' (expected " +
                                                (isAgent ? "agent, base, joints" : "object, pose") +
                                                ")");
    }
    const json& who = isAgent ? ch["agent"] : ch["object"];
    const std::string whoPath = at + (isAgent ? "/agent" : "/object");
    if (!who.is_string()) throw gtp::SceneError(whoPath, "expected a name");
    const std::string name = who.get<std::string>();
    if (isAgent) {
      op.agent = c.world->agentIndex(name);
      if (op.agent < 0) throw gtp::SceneError(whoPath, "no agent '" + name + "' in the scene");
      if (!ch.contains("base") && !ch.contains("joints"))
        throw gtp::SceneError(at, "give 'base' and/or 'joints'");
      if (ch.contains("base"))
        op.base = parseWith(json{{"locations", {{{"name", "x"}, {"pose", ch["base"]}}}}},
                            "/locations/0/pose", at + "/base",
                            [](const gtp::SceneDesc& d) { return *d.locations[0].pose; });
      if (ch.contains("joints")) {
        const json& js = ch["joints"];
        if (!js.is_object()) throw gtp::SceneError(at + "/joints", "expected an object");
        const auto& model = *c.world->agent(op.agent).model;
        for (auto it = js.begin(); it != js.end(); ++it) {
          const std::string jp = at + "/joints/" + it.key();
          if (!it.value().is_number()) throw gtp::SceneError(jp, "expected a number");
          if (model.variableIndex(it.key()) < 0)
            throw gtp::SceneError(jp,
                                  "agent '" + name + "' has no movable joint '" + it.key() + "'");
          op.joints.emplace_back(it.key(), it.value().get<double>());
        }
      }
    } else {
      op.object = c.world->objectIndex(name);
      if (op.object < 0)
        throw gtp::SceneError(whoPath, "no object or furniture '" + name + "' in the scene");
      if (!ch.contains("pose")) throw gtp::SceneError(at, "missing 'pose'");
      op.pose = parseWith(json{{"objects",
                                {{{"name", "x"},
                                  {"shape", {{"type", "sphere"}, {"radius", 0.1}}},
                                  {"pose", ch["pose"]}}}}},
                          "/objects/0/pose", at + "/pose",
                          [](const gtp::SceneDesc& d) { return d.objects[0].pose; });
    }
    parsed.push_back(std::move(op));
  }
  std::lock_guard lock(c.mutex);
  for (Op& op : parsed) c.ops.push_back(std::move(op));
  if (c.searching) return {{"deferred", parsed.size()}};
  c.drain();
  return {{"applied", parsed.size()}};
}

json SessionGeometry::applyExecuted(const Model& model, uint32_t action,
                                    const std::vector<Value>& args, const json& planAction) {
  Core& c = *core_;
  Op op;
  op.executed = true;
  op.model = &model;
  op.action = action;
  op.args = args;
  op.name = planAction.value("name", "?");
  if (planAction.contains("attachments") && planAction["attachments"].is_array())
    for (const auto& a : planAction["attachments"])
      if (a.is_object() && movesWorld(a.value("predicate", "")))
        op.alternative = a.value("alternative", 0u);
  std::lock_guard lock(c.mutex);
  if (c.searching) {
    c.ops.push_back(std::move(op));
    return {{"deferred", true}};
  }
  c.drain();
  c.ops.push_back(std::move(op));
  // Applied now (drain's loop, with the answer kept).
  Op& mine = c.ops.back();
  mine.before = c.world->snapshot();
  mine.applied = true;
  ++c.changesApplied;
  ++c.next;
  const uint64_t before = c.adapter->stats().applied;
  std::string why = c.adapter->applyExecuted(model, action, mine.args, mine.alternative);
  c.drain();
  if (!why.empty()) return {{"applied", false}, {"reason", why}};
  if (c.adapter->stats().applied == before) return nullptr;
  return {{"applied", true}};
}

size_t SessionGeometry::mark() {
  std::lock_guard lock(core_->mutex);
  return core_->end();
}

void SessionGeometry::rollback(size_t mark) {
  Core& c = *core_;
  std::unique_lock lock(c.mutex);
  if (mark >= c.end()) return;
  if (c.next > mark) {
    c.idle.wait(lock, [&] { return !c.searching; });
    if (mark >= c.opsBase) {
      const Op& first = c.ops[mark - c.opsBase];
      if (first.before) c.world->restore(*first.before);
      c.changesApplied -= c.next - mark;
    }
    c.next = mark;
  }
  while (c.end() > mark && !c.ops.empty()) c.ops.pop_back();
  if (!c.searching) c.refresh();
}

json SessionGeometry::stateJson() {
  std::lock_guard lock(core_->mutex);
  json out = core_->state;
  out["pending_changes"] = core_->end() - core_->next;
  out["searching"] = core_->searching;
  return out;
}

}  // namespace hatp::server
