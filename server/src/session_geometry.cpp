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

#include "hatp/gtp/occupancy.hpp"
#include "hatp/gtp/planner_adapter.hpp"
#include "hatp/gtp/recheck.hpp"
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

// A scene change, an executed action or an occupancy update, applied to the world in order.
struct Op {
  bool executed = false;
  // Occupancy update: held until the update is journaled (commit()).
  enum class Occupancy : uint8_t { None, Cloud, Occupied, Free, Clear };
  Occupancy occupancy = Occupancy::None;
  bool held = false;
  std::vector<float> xyz;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  double maxRange = -1;
  Eigen::AlignedBox3d box;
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

// The geometric alternative the plan chose for an action (its attachment of a predicate
// that moves the world), 0 when none.
uint32_t alternativeOf(const json& planAction) {
  uint32_t alternative = 0;
  if (planAction.contains("attachments") && planAction["attachments"].is_array())
    for (const auto& a : planAction["attachments"])
      if (a.is_object() && movesWorld(a.value("predicate", "")))
        alternative = a.value("alternative", 0u);
  return alternative;
}

// A plan's stored geometric solutions, and what changed since they were last checked.
struct Kept {
  std::string planId;
  gtp::StoredPlan plan;
  gtp::ChangedRegion pending;
  gtp::RecheckReport report;
};
constexpr size_t kPlansKept = 8;  // the current plan, its replacement, a few what-ifs
constexpr size_t kPendingBoxes = 1024;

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

json shapeJson(const gtp::Shape& shape) {
  switch (shape.type) {
    case gtp::Shape::Type::Box:
      return {{"type", "box"}, {"size", {shape.size.x(), shape.size.y(), shape.size.z()}}};
    case gtp::Shape::Type::Cylinder:
      return {{"type", "cylinder"}, {"radius", shape.radius}, {"length", shape.length}};
    case gtp::Shape::Type::Sphere:
      return {{"type", "sphere"}, {"radius", shape.radius}};
  }
  return nullptr;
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
  uint64_t pointsInserted = 0;
  // The occupied leaves, counted when asked (a walk over the octree) and not after each cloud.
  std::optional<size_t> occupiedLeaves;
  json state;
  std::deque<Kept> kept;  // newest last
  std::string answering;  // the plan whose stored answers the adapter gives (useStoredAnswers)
  bool answersFresh = false;

  Kept* find(const std::string& planId) {
    for (Kept& k : kept)
      if (k.planId == planId) return &k;
    return nullptr;
  }
  // Every kept plan is to be re-checked against `region`.
  void changed(const gtp::ChangedRegion& region) {
    if (region.empty()) return;
    for (Kept& k : kept) {
      k.pending.merge(region);
      // A plan not checked for long (a what-if, one whose replacement is being planned) under
      // a stream of clouds: its boxes are folded into their bounds (conservative: more steps
      // re-checked), so memory stays bounded.
      for (auto* boxes : {&k.pending.boxes, &k.pending.freed})
        if (boxes->size() > kPendingBoxes) {
          Eigen::AlignedBox3d all;
          for (const auto& b : *boxes) all.extend(b);
          *boxes = {all};
        }
    }
  }
  // The effects of actions under way (the world is ours: no search runs, or it is the search's
  // own start). Failures are logged: the world then lacks that effect.
  void applyRunning(const std::vector<SessionGeometry::Running>& running) {
    for (const auto& r : running) {
      if (!r.model) continue;
      std::string why =
          adapter->applyExecuted(*r.model, r.action, r.args, alternativeOf(r.planAction));
      if (!why.empty())
        spdlog::warn("geometry of running action {}: not assumed: {}",
                     r.planAction.value("name", "?"), why);
    }
  }

  size_t end() const { return opsBase + ops.size(); }
  // Under `mutex`, no search running.
  void drain() {
    for (; next < end(); ++next) {
      Op& op = ops[next - opsBase];
      if (op.held) break;  // not journaled yet
      if (op.occupancy != Op::Occupancy::None) {
        applyOccupancy(op);
        continue;
      }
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
      if (!kept.empty()) changed(gtp::changedSince(*world, *op.before));
    }
    while (ops.size() > kOpsKept && opsBase < next) {
      ops.pop_front();
      ++opsBase;
    }
    refresh();
  }
  // An occupancy update: applied for good (the octree is not in snapshots, and a held op is
  // only released once journaled, so it is never rolled back).
  void applyOccupancy(Op& op) {
    op.applied = true;
    ++changesApplied;
    gtp::OccupancyMap& map = world->occupancy();
    try {
      gtp::OccupancyChange change;
      switch (op.occupancy) {
        case Op::Occupancy::Cloud:
          change = map.insertPointCloud(std::span<const float>(op.xyz), op.origin, op.maxRange);
          pointsInserted += op.xyz.size() / 3;
          break;
        case Op::Occupancy::Occupied:
        case Op::Occupancy::Free:
          change = map.setBox(op.box, op.occupancy == Op::Occupancy::Occupied);
          break;
        case Op::Occupancy::Clear:
          change = map.clearBox(op.box);
          break;
        case Op::Occupancy::None:
          break;
      }
      changed(gtp::ChangedRegion::fromOccupancy(change));
    } catch (const std::exception& e) {  // checked before: not expected
      spdlog::error("occupancy update not applied: {}", e.what());
    }
    op.xyz = {};  // the points are in the map (and the journal) now
    op.xyz.shrink_to_fit();
    occupiedLeaves.reset();
  }
  void refresh() {
    json agents = json::object(), objects = json::object(), furniture = json::object();
    for (const auto& a : world->agents()) {
      // What the agent covers on the floor now (its links' bounds), for the page's map.
      Eigen::AlignedBox3d box;
      for (const auto& b : a.bodies) box.extend(world->collision().bounds(b.body));
      json footprint = nullptr;
      if (!box.isEmpty()) footprint = {box.min().x(), box.min().y(), box.max().x(), box.max().y()};
      agents[a.name] = {{"kind", a.kind},
                        {"base", {{"x", a.base.x}, {"y", a.base.y}, {"theta", a.base.theta}}},
                        {"footprint", footprint},
                        {"holds", json::array()}};
    }
    for (const auto& o : world->objects()) {
      json j = {{"pose", pose3Json(o.pose)}, {"shape", shapeJson(o.shape)}};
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
    json locations = json::object();
    for (const auto& l : world->locations())
      locations[l.name] = l.pose
                              ? json{{"x", l.pose->x}, {"y", l.pose->y}, {"theta", l.pose->theta}}
                              : json{{"min", {l.region.min().x(), l.region.min().y()}},
                                     {"max", {l.region.max().x(), l.region.max().y()}}};
    const auto& bounds = world->bounds();
    state = {{"name", world->name()},
             {"bounds",
              {{"min", {bounds.min().x(), bounds.min().y()}},
               {"max", {bounds.max().x(), bounds.max().y()}}}},
             {"locations", locations},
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
  gtp::GeometricSnapshot start;    // the world as it was
  gtp::GeometricSnapshot planned;  // ... with the running actions' effects: the plan's start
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

void SessionGeometry::Search::keep(const std::string& planId, const Plan& plan) {
  Core& c = *state_->core;
  c.world->restore(state_->planned);  // the world the plan starts from
  Kept k;
  k.planId = planId;
  k.plan = c.adapter->storedPlan(plan);
  if (k.plan.steps.empty()) return;
  std::lock_guard lock(c.mutex);
  c.kept.push_back(std::move(k));
  while (c.kept.size() > kPlansKept) c.kept.pop_front();
  c.answersFresh = false;  // a plan of the same id may have been dropped and kept again
}

std::unique_ptr<SessionGeometry::Search> SessionGeometry::trySearch(
    const GeometryOptions& o, std::function<void()> resume, const std::vector<Running>& running) {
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
  c.applyRunning(running);
  st->planned = c.world->snapshot();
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
  if (!c.searching) c.drain();
  // Behind a running search, or an occupancy update of the same group not journaled yet.
  if (c.next < c.end()) return {{"deferred", parsed.size()}};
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
  op.alternative = alternativeOf(planAction);
  std::lock_guard lock(c.mutex);
  if (!c.searching) c.drain();
  if (c.searching || c.next < c.end()) {  // behind a search or a held occupancy update
    c.ops.push_back(std::move(op));
    return {{"deferred", true}};
  }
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

namespace {

// [x, y, z] at `path` (the schema checked the shape; the values are checked here).
Eigen::Vector3d vec3(const json& v, const std::string& path) {
  if (!v.is_array() || v.size() != 3) throw gtp::SceneError(path, "expected [x, y, z]");
  Eigen::Vector3d out;
  for (int a = 0; a < 3; ++a) {
    if (!v[a].is_number())
      throw gtp::SceneError(path + "/" + std::to_string(a), "expected a number");
    out[a] = v[a].get<double>();
  }
  return out;
}

const json& member(const json& item, const char* key, const std::string& at) {
  if (!item.contains(key)) throw gtp::SceneError(at, std::string("missing '") + key + "'");
  return item[key];
}

// OccupancyInputError's field ("points[17].y", "points.origin", "box.max") as a JSON path
// under the item at `at`, and the message with the point's index.
gtp::SceneError inputError(const gtp::OccupancyInputError& e, const std::string& at) {
  const std::string& f = e.field();
  std::string message = e.what();
  if (f == "points.origin") return gtp::SceneError(at + "/origin", message);
  if (f.rfind("box.", 0) == 0) return gtp::SceneError(at + "/" + f.substr(4), message.substr(4));
  return gtp::SceneError(at + "/points", message);
}

}  // namespace

json SessionGeometry::applyOccupancy(const json& items) {
  Core& c = *core_;
  if (!items.is_array()) throw gtp::SceneError("", "expected an array");
  const Eigen::AlignedBox3d limits = c.world->occupancyLimits();
  std::vector<Op> parsed;
  size_t points = 0, boxes = 0;
  for (size_t i = 0; i < items.size(); ++i) {
    const json& item = items[i];
    const std::string at = "/" + std::to_string(i);
    if (!item.is_object()) throw gtp::SceneError(at, "expected an object");
    const json& type = member(item, "type", at);
    const std::string t = type.is_string() ? type.get<std::string>() : "";
    Op op;
    op.held = true;
    try {
      if (t == "cloud") {
        for (auto it = item.begin(); it != item.end(); ++it)
          if (it.key() != "type" && it.key() != "origin" && it.key() != "points" &&
              it.key() != "max_range")
            throw gtp::SceneError(at + "/" + it.key(),
                                  "unknown property of a cloud (expected origin, points, "
                                  "max_range)");
        op.occupancy = Op::Occupancy::Cloud;
        const json& text = member(item, "points", at);
        if (!text.is_string())
          throw gtp::SceneError(at + "/points",
                                "expected base64 of little-endian float32 x, y, z per point");
        op.xyz = gtp::decodePointsBase64(text.get_ref<const std::string&>(), "points");
        op.origin = vec3(member(item, "origin", at), at + "/origin");
        if (item.contains("max_range")) {
          const json& r = item["max_range"];
          if (!r.is_number() || !(r.get<double>() > 0))
            throw gtp::SceneError(at + "/max_range", "expected a positive number of metres");
          op.maxRange = r.get<double>();
        }
        gtp::OccupancyMap::validatePointCloud(op.xyz, op.origin, limits, "points");
        points += op.xyz.size() / 3;
      } else if (t == "occupied" || t == "free" || t == "clear") {
        for (auto it = item.begin(); it != item.end(); ++it)
          if (it.key() != "type" && it.key() != "min" && it.key() != "max")
            throw gtp::SceneError(at + "/" + it.key(),
                                  "unknown property of a box (expected min, max)");
        op.occupancy = t == "occupied" ? Op::Occupancy::Occupied
                       : t == "free"   ? Op::Occupancy::Free
                                       : Op::Occupancy::Clear;
        op.box = Eigen::AlignedBox3d(vec3(member(item, "min", at), at + "/min"),
                                     vec3(member(item, "max", at), at + "/max"));
        gtp::OccupancyMap::validateBox(op.box, limits, "box");
        ++boxes;
      } else {
        throw gtp::SceneError(at + "/type", "expected cloud, occupied, free or clear");
      }
    } catch (const gtp::OccupancyInputError& e) {
      throw inputError(e, at);
    }
    parsed.push_back(std::move(op));
  }
  std::lock_guard lock(c.mutex);
  for (Op& op : parsed) c.ops.push_back(std::move(op));
  return {{"points", points}, {"boxes", boxes}};
}

void SessionGeometry::commit() {
  Core& c = *core_;
  std::lock_guard lock(c.mutex);
  bool released = false;
  for (Op& op : c.ops) {
    released = released || op.held;
    op.held = false;
  }
  if (released && !c.searching) c.drain();
}

// Reading the octree while a search runs is safe: searches only read it (updates wait for
// them under `mutex`).
std::string SessionGeometry::occupancySnapshot() {
  Core& c = *core_;
  std::lock_guard lock(c.mutex);
  return c.world->occupancy().serialize(gtp::OccupancyMap::Format::Full);
}

void SessionGeometry::restoreOccupancy(const std::string& bytes) {
  Core& c = *core_;
  std::unique_lock lock(c.mutex);
  c.idle.wait(lock, [&] { return !c.searching; });
  c.world->occupancy().assign(bytes);
  c.occupiedLeaves.reset();
  c.adapter->clearCache();
  c.refresh();
}

json SessionGeometry::occupancyJson(bool keys) {
  Core& c = *core_;
  std::lock_guard lock(c.mutex);
  const gtp::OccupancyMap& map = c.world->occupancy();
  json voxels = json::array();
  for (const auto& v : map.occupiedVoxels())
    voxels.push_back({v.center.x(), v.center.y(), v.center.z(), v.size});
  json out = {{"resolution", map.resolution()},      {"version", map.version()},
              {"occupied", voxels.size()},           {"points_inserted", c.pointsInserted},
              {"pending_changes", c.end() - c.next}, {"voxels", std::move(voxels)}};
  if (keys) {
    json k = json::array();
    for (const auto& key : map.occupiedKeys()) k.push_back({key[0], key[1], key[2]});
    out["keys"] = std::move(k);
  }
  return out;
}

std::optional<SessionGeometry::Broken> SessionGeometry::recheck(
    const std::string& planId, const std::vector<bool>& done, const std::vector<Running>& running) {
  Core& c = *core_;
  std::lock_guard lock(c.mutex);
  if (c.searching) return std::nullopt;  // its changes stay pending
  c.drain();
  Kept* k = c.find(planId);
  if (!k || k->pending.empty()) return std::nullopt;
  const gtp::GeometricSnapshot now = c.world->snapshot();
  c.applyRunning(running);
  gtp::RecheckOptions options;
  options.executed = done;
  k->report = gtp::recheckPlan(*c.world, k->plan, k->pending, options);
  c.world->restore(now);
  k->pending = {};
  c.adapter->setStoredAnswers(k->plan, &k->report);
  c.answering = planId;
  c.answersFresh = true;
  if (k->report.ok()) return std::nullopt;
  const gtp::StepVerdict& v = k->report.broken.front();
  return Broken{v.action, v.reason, k->report.toJson(k->plan)};
}

void SessionGeometry::useStoredAnswers(const std::string& planId) {
  Core& c = *core_;
  std::lock_guard lock(c.mutex);
  // Called before every replay: the answers are rebuilt only when the plan or its report
  // changed since.
  if (c.answering == planId && c.answersFresh) return;
  c.answering = planId;
  c.answersFresh = true;
  if (Kept* k = c.find(planId))
    c.adapter->setStoredAnswers(k->plan, k->report.checked.empty() ? nullptr : &k->report);
  else
    c.adapter->clearStoredAnswers();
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
  Core& c = *core_;
  json out = c.state;
  out["pending_changes"] = c.end() - c.next;
  const gtp::OccupancyMap& map = c.world->occupancy();  // read-only: safe beside a search
  if (!c.occupiedLeaves) c.occupiedLeaves = map.occupiedCount();
  out["occupancy"] = {{"resolution", map.resolution()},
                      {"occupied", *c.occupiedLeaves},
                      {"version", map.version()},
                      {"points_inserted", c.pointsInserted}};
  out["searching"] = core_->searching;
  return out;
}

}  // namespace hatp::server
