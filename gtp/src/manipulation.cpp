#include "hatp/gtp/manipulation.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>

#include "hatp/gtp/world.hpp"

namespace hatp::gtp {

namespace {

using Clock = std::chrono::steady_clock;
constexpr double kPi = std::numbers::pi;

double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// The tool frame with x along `approach` and y along `closing` (both unit, orthogonal).
Eigen::Isometry3d toolFrame(const Eigen::Vector3d& position, const Eigen::Vector3d& approach,
                            const Eigen::Vector3d& closing) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  Eigen::Matrix3d r;
  r.col(0) = approach.normalized();
  r.col(1) = closing.normalized();
  r.col(2) = r.col(0).cross(r.col(1));
  t.linear() = r;
  t.translation() = position;
  return t;
}

Eigen::Isometry3d along(double x, double y, double z) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = Eigen::Vector3d(x, y, z);
  return t;
}

// How deep the tool point sits inside the face it approaches: shallow, so that the palm (just
// behind the tool point on the shipped models) stays outside.
double graspDepth(double halfExtent) {
  return std::min(halfExtent, 0.008);
}

std::string fmt(double v, int precision = 3) {
  std::ostringstream s;
  s.precision(precision);
  s << v;
  return s.str();
}

nlohmann::json poseJson(const Eigen::Isometry3d& p) {
  Eigen::Quaterniond q(p.linear());
  auto r = [](double v) { return std::round(v * 1e6) / 1e6; };
  return {{"xyz", {r(p.translation().x()), r(p.translation().y()), r(p.translation().z())}},
          {"quaternion", {r(q.w()), r(q.x()), r(q.y()), r(q.z())}}};
}

// Failure counts by kind, for the reason of a task that found nothing.
class Failures {
 public:
  void add(const std::string& kind, const std::string& detail = "") {
    ++counts_[kind];
    if (!detail.empty()) details_[kind] = detail;
  }
  std::string summary(const std::string& what, int tried) const {
    std::ostringstream s;
    s << "no feasible " << what << " among " << tried << " tried";
    if (!counts_.empty()) {
      s << " (";
      bool first = true;
      for (const auto& [k, n] : counts_) {
        s << (first ? "" : ", ") << n << " " << k;
        first = false;
      }
      s << ")";
    }
    // The most frequent kind's last detail.
    std::string kind;
    int most = 0;
    for (const auto& [k, n] : counts_)
      if (n > most && details_.count(k)) {
        most = n;
        kind = k;
      }
    if (!kind.empty()) s << "; e.g. " << kind << ": " << details_.at(kind);
    return s.str();
  }

 private:
  std::map<std::string, int> counts_;
  std::map<std::string, std::string> details_;
};

// Restores the world's geometric state when a candidate has been tried.
class Scratch {
 public:
  explicit Scratch(GeometricWorld& world) : world_(world), saved_(world.snapshot()) {}
  ~Scratch() { world_.restore(saved_); }
  void reset() { world_.restore(saved_); }

 protected:
  GeometricWorld& world_;
  GeometricSnapshot saved_;
};

// A task's guard: restores the world when the task returns, and is what the motions' contexts
// (ArmPath::context) are taken against: the changes from the task's starting world to the world
// in which a motion is checked.
class TaskGuard : public Scratch {
 public:
  explicit TaskGuard(GeometricWorld& world) : Scratch(world), outer_(current) {
    if (!outer_) current = this;  // nested tasks (makeAccessible's checks) share the outer's
  }
  ~TaskGuard() {
    if (!outer_) current = nullptr;
  }
  static std::vector<WorldChange> context(const GeometricWorld& world) {
    return current ? diffChanges(world, current->saved_) : std::vector<WorldChange>{};
  }

 private:
  // The changes that turn `from` into the world's state.
  static std::vector<WorldChange> diffChanges(const GeometricWorld& world,
                                              const GeometricSnapshot& from) {
    std::vector<WorldChange> out;
    for (size_t a = 0; a < world.agents().size(); ++a) {
      const Agent& agent = world.agents()[a];
      if (!(agent.base == from.bases[a])) {
        WorldChange c;
        c.kind = WorldChange::Kind::Base;
        c.agent = int(a);
        c.base = agent.base;
        out.push_back(c);
      }
      if (agent.joints.size() != from.joints[a].size() || agent.joints != from.joints[a]) {
        WorldChange c;
        c.kind = WorldChange::Kind::Joints;
        c.agent = int(a);
        c.joints = agent.joints;
        out.push_back(c);
      }
    }
    for (size_t o = 0; o < world.objects().size(); ++o) {
      const Object& obj = world.objects()[o];
      WorldChange c;
      c.object = int(o);
      if (obj.heldBy) {
        if (from.holds[o] && *from.holds[o] == *obj.heldBy) continue;
        c.kind = WorldChange::Kind::Hold;
        c.agent = obj.heldBy->agent;
        c.link = obj.heldBy->link;
        c.pose = obj.heldBy->linkToObject;
      } else {
        if (!from.holds[o] && from.objectPoses[o].matrix() == obj.pose.matrix()) continue;
        c.kind = WorldChange::Kind::Place;
        c.pose = obj.pose;
      }
      out.push_back(c);
    }
    return out;
  }

  TaskGuard* outer_;
  static thread_local TaskGuard* current;
};
thread_local TaskGuard* TaskGuard::current = nullptr;

struct IkTry {
  bool ok = false;
  Eigen::VectorXd q;  // chain joints
  std::string why;
};

// IK of `effector` to a world pose, checked for collisions (ignoring `ignoreObject` near the
// hand). The world is unchanged.
IkTry solveFor(GeometricWorld& world, int agent, int effector, const Eigen::Isometry3d& target,
               const Eigen::VectorXd& seedQ, IkOptions ik, uint64_t seed, int ignoreObject) {
  IkTry t;
  const KinematicChain& chain = world.agent(agent).effectors[size_t(effector)].chain;
  const Eigen::Isometry3d local = world.chainBasePose(agent, effector).inverse() * target;
  std::string why;
  ik.seed = seed;
  // The shipped human arm has four joints and no wrist: its hand goes to the grasp point and
  // the hand's orientation follows.
  if (world.agent(agent).kind == "human") ik.orientation = false;
  ik.accept = [&](const Eigen::VectorXd& q) {
    return armStateValid(world, agent, effector, q, ignoreObject, &why);
  };
  IkResult r = solveIk(chain, local, seedQ, ik);
  t.ok = r.ok;
  t.q = r.q;
  if (!r.ok) t.why = r.rejected ? "in collision (" + why + ")" : "out of reach";
  return t;
}

Eigen::VectorXd withChain(const GeometricWorld& world, int agent, int effector,
                          const Eigen::VectorXd& chainQ) {
  Eigen::VectorXd full = world.agent(agent).joints;
  world.agent(agent).effectors[size_t(effector)].chain.insert(chainQ, full);
  return full;
}

// The effector whose chain ends at the link holding the object, or -1.
int holdingEffector(const GeometricWorld& world, int agent, int object) {
  const Object& o = world.object(object);
  if (!o.heldBy || o.heldBy->agent != agent) return -1;
  const Agent& a = world.agent(agent);
  for (size_t e = 0; e < a.effectors.size(); ++e)
    if (a.effectors[e].chain.tipLink() == o.heldBy->link) return int(e);
  return -1;
}

// The tool pose in the object's frame for an object held by the effector.
Eigen::Isometry3d heldObjectToTool(const GeometricWorld& world, int agent, int effector,
                                   int object) {
  const Object& o = world.object(object);
  return o.heldBy->linkToObject.inverse() *
         world.agent(agent).effectors[size_t(effector)].chain.tool();
}

struct GraspCandidate {
  Grasp grasp;
  double score = 0;
};

// The agent's grasps of the object as it lies now, best first: approaches from below are
// dropped, then `preferred` (a world direction the hand should move along) orders them; ties
// keep a seeded order.
std::vector<GraspCandidate> orderedGrasps(const GeometricWorld& world, int agent, int object,
                                          int effector, const Eigen::Vector3d& preferred,
                                          uint64_t seed) {
  const Agent& a = world.agent(agent);
  const Object& o = world.object(object);
  std::vector<GraspCandidate> out;
  for (size_t e = 0; e < a.effectors.size(); ++e) {
    if (effector >= 0 && int(e) != effector) continue;
    for (Grasp g : sampleGrasps(o.shape, a.effectors[e].maxOpening)) {
      g.effector = int(e);
      Eigen::Vector3d approach = o.pose.linear() * g.objectToTool.linear().col(0);
      if (approach.z() > 0.5) continue;  // from below: the support is in the way
      out.push_back({g, approach.dot(preferred)});
    }
  }
  Rng rng(seed * 0x9E3779B97F4A7C15ull + 3);
  for (size_t i = out.size(); i > 1; --i) std::swap(out[i - 1], out[size_t(rng.next() % i)]);
  std::stable_sort(out.begin(), out.end(), [](const GraspCandidate& x, const GraspCandidate& y) {
    return std::round(x.score * 4) > std::round(y.score * 4);
  });
  return out;
}

// The chain's joints in the agent's navigation posture: where every arm goes once its hand is
// empty again.
Eigen::VectorXd postureJoints(const GeometricWorld& world, int agent, int effector) {
  const Agent& a = world.agent(agent);
  return a.effectors[size_t(effector)].chain.extract(a.navigationPosture);
}

// Where the arm goes with what it holds: a robot's navigation posture; a human keeps the arm
// where it is (`current`).
Eigen::VectorXd carryJoints(const GeometricWorld& world, int agent, int effector,
                            const Eigen::VectorXd& current) {
  if (world.agent(agent).kind == "human") return current;
  return postureJoints(world, agent, effector);
}

// The centre of the chain's reach ball, in the world.
Eigen::Vector3d reachCenter(const GeometricWorld& world, int agent, int effector) {
  return world.chainBasePose(agent, effector) *
         world.agent(agent).effectors[size_t(effector)].chain.reachCenter();
}

WorldChange jointsChange(int agent, Eigen::VectorXd joints) {
  WorldChange c;
  c.kind = WorldChange::Kind::Joints;
  c.agent = agent;
  c.joints = std::move(joints);
  return c;
}

WorldChange holdChange(int agent, int object, int link, const Eigen::Isometry3d& linkToObject) {
  WorldChange c;
  c.kind = WorldChange::Kind::Hold;
  c.agent = agent;
  c.object = object;
  c.link = link;
  c.pose = linkToObject;
  return c;
}

bool motion(GeometricWorld& world, int agent, int effector, const Eigen::VectorXd& from,
            const Eigen::VectorXd& to, const std::string& label, const TaskOptions& o,
            uint32_t salt, TaskResult& r, std::string& why) {
  ArmMotionOptions mo = o.motion;
  mo.seed = o.seed * 7919u + salt;
  ArmMotionResult m = planArmMotion(world, agent, effector, from, to, mo);
  r.checks += m.checks;
  if (!m.ok) {
    why = label + " motion: " + m.reason;
    return false;
  }
  m.path.label = label;
  m.path.context = TaskGuard::context(world);
  r.motions.push_back(std::move(m.path));
  return true;
}

bool segment(GeometricWorld& world, int agent, int effector, const Eigen::VectorXd& a,
             const Eigen::VectorXd& b, const std::string& label, int ignoreObject, TaskResult& r,
             std::string& why) {
  std::string w;
  if (!armSegmentValid(world, agent, effector, a, b, 0.02, ignoreObject, &w, &r.checks)) {
    why = label + " segment in collision: " + w;
    return false;
  }
  ArmPath p;
  p.agent = agent;
  p.effector = effector;
  p.label = label;
  p.waypoints = {a, b};
  p.ignoreObject = ignoreObject;
  p.context = TaskGuard::context(world);
  r.motions.push_back(std::move(p));
  return true;
}

TaskResult begin(const char* task) {
  TaskResult r;
  r.task = task;
  return r;
}

TaskResult& fail(TaskResult& r, Clock::time_point t0, std::string reason) {
  r.ok = false;
  r.reason = std::move(reason);
  r.motions.clear();
  r.changes.clear();
  r.seconds = since(t0);
  return r;
}

TaskResult& succeed(TaskResult& r, Clock::time_point t0) {
  r.ok = true;
  r.reason.clear();
  r.seconds = since(t0);
  return r;
}

// The candidate loop of every task: the candidates from `firstCandidate` on, at most
// `maxCandidates` of them, in order. `attempt(i, failures)` returns true when candidate i works
// (having filled `r`), or false having recorded why not in `failures`. The task succeeds with the
// first that works (r.candidate), or fails with `reason(failures, tried)`; timed from t0.
template <class Attempt, class Reason>
TaskResult& tryCandidates(TaskResult& r, Clock::time_point t0, const TaskOptions& o,
                          Attempt&& attempt, Reason&& reason) {
  Failures failures;
  int tried = 0;
  for (int i = std::max(0, o.firstCandidate); i < r.candidates && tried < o.maxCandidates; ++i) {
    ++tried;
    if (attempt(i, failures)) {
      r.candidate = i;
      return succeed(r, t0);
    }
  }
  return fail(r, t0, reason(failures, tried));
}

// The effector with which `agent` holds `object`; -1, with `r` failed, when it does not hold it.
int heldOrFail(const GeometricWorld& world, int agent, int object, TaskResult& r,
               Clock::time_point t0) {
  const int eff = holdingEffector(world, agent, object);
  if (eff < 0)
    fail(r, t0,
         "'" + world.agent(agent).name + "' does not hold '" + world.object(object).name + "'");
  return eff;
}

// The reason of a task whose candidates all failed: "<head>: no feasible <candidate> among N
// tried (counts by kind); e.g. ...".
auto cannot(std::string head, const char* candidate) {
  return [head = std::move(head), candidate](const Failures& failures, int tried) {
    return head + ": " + failures.summary(candidate, tried);
  };
}

// Places the held object at P: IK at P and above it, the motion there from the current joints,
// release, retreat and the motion to the carry posture. Appends motions and changes to `r`.
bool placeAt(GeometricWorld& world, int agent, int effector, int object, const Eigen::Isometry3d& P,
             const TaskOptions& o, uint32_t salt, TaskResult& r, Failures& failures) {
  const Object& obj = world.object(object);
  CollisionQuery probe;
  probe.ignore = {obj.body};
  probe.ignoreAgent = agent;
  CollisionReport report;
  if (world.collision().checkShape(obj.shape, P, probe, &report)) {
    failures.add("placements in collision", world.collision().describe(report));
    return false;
  }
  const Eigen::Isometry3d objectToTool = heldObjectToTool(world, agent, effector, object);
  const Eigen::Isometry3d place = P * objectToTool;
  const Eigen::Isometry3d above = along(0, 0, o.liftHeight) * place;
  const Eigen::VectorXd q0 = chainJoints(world, agent, effector);
  const uint64_t seed = o.seed * 1000003ull + salt;
  IkTry atPlace = solveFor(world, agent, effector, place, q0, o.ik, seed, -1);
  if (!atPlace.ok) {
    failures.add("placements unreachable", atPlace.why);
    return false;
  }
  IkTry atAbove = solveFor(world, agent, effector, above, atPlace.q, o.ik, seed + 1, -1);
  if (!atAbove.ok) {
    failures.add("placements unreachable from above", atAbove.why);
    return false;
  }
  std::string why;
  if (o.planMotions) {
    if (!motion(world, agent, effector, q0, atAbove.q, "reach", o, salt * 4 + 1, r, why) ||
        !segment(world, agent, effector, atAbove.q, atPlace.q, "lower", -1, r, why)) {
      failures.add("placements without motion", why);
      r.motions.clear();
      return false;
    }
  }
  // Release: from here on the world has the object on the support.
  Scratch scratch(world);
  world.setJoints(agent, withChain(world, agent, effector, atPlace.q));
  world.detach(object);
  world.setObjectPose(object, P);
  const Eigen::Isometry3d retreat = place * along(-o.approachDistance, 0, 0);
  IkTry atRetreat = solveFor(world, agent, effector, retreat, atPlace.q, o.ik, seed + 2, -1);
  if (!atRetreat.ok) {
    failures.add("placements without retreat", atRetreat.why);
    r.motions.clear();
    return false;
  }
  const Eigen::VectorXd carry = postureJoints(world, agent, effector);
  if (o.planMotions) {
    if (!segment(world, agent, effector, atPlace.q, atRetreat.q, "retreat", object, r, why) ||
        !motion(world, agent, effector, atRetreat.q, carry, "carry", o, salt * 4 + 2, r, why)) {
      failures.add("placements without motion", why);
      r.motions.clear();
      return false;
    }
  } else if (!armStateValid(world, agent, effector, carry, -1, &why)) {
    failures.add("placements with the carry posture in collision", why);
    return false;
  }
  r.objectPose = P;
  WorldChange release;
  release.kind = WorldChange::Kind::Place;
  release.object = object;
  release.pose = P;
  r.changes = {release, jointsChange(agent, withChain(world, agent, effector, carry))};
  return true;
}

// The object's placements sampled on `support` (-1: on every support), with their support.
std::vector<std::pair<int, Eigen::Isometry3d>> placements(const GeometricWorld& world, int object,
                                                          int support, const TaskOptions& o) {
  std::vector<int> supports;
  if (support >= 0) {
    supports.push_back(support);
  } else {
    for (size_t i = 0; i < world.supports().size(); ++i) supports.push_back(int(i));
  }
  std::vector<std::pair<int, Eigen::Isometry3d>> out;
  for (int s : supports)
    for (const auto& p : samplePlacements(world, object, s, o.placementSamples, o.seed))
      out.emplace_back(s, p);
  return out;
}

// Whether `agent` (standing where it is) can grasp the object in its current pose; the grasp
// and the joints on success.
bool graspable(GeometricWorld& world, int agent, int object, const TaskOptions& o, uint64_t seed,
               Grasp* grasp, Eigen::VectorXd* q, std::string* why, int maxGrasps = 24) {
  const Agent& a = world.agent(agent);
  const Eigen::Vector3d toObject =
      world.object(object).pose.translation() - Eigen::Vector3d(a.base.x, a.base.y, 0);
  Eigen::Vector3d preferred(toObject.x(), toObject.y(), 0);
  if (preferred.norm() > 1e-9) preferred.normalize();
  auto grasps = orderedGrasps(world, agent, object, o.effector, preferred, seed);
  if (grasps.empty()) {
    if (why) *why = "no grasp fits the hands of '" + a.name + "'";
    return false;
  }
  int tried = 0;
  for (const auto& g : grasps) {
    if (++tried > maxGrasps) break;
    const Eigen::Isometry3d target = world.object(object).pose * g.grasp.objectToTool;
    IkTry t = solveFor(world, agent, g.grasp.effector, target,
                       chainJoints(world, agent, g.grasp.effector), o.ik, seed + tried, object);
    if (t.ok) {
      if (grasp) *grasp = g.grasp;
      if (q) *q = t.q;
      return true;
    }
    if (why) *why = t.why;
  }
  if (why) *why = "no grasp of " + std::to_string(std::min(tried, maxGrasps)) + " tried: " + *why;
  return false;
}

}  // namespace

// ------------------------------------------------------------------ sampling

std::vector<Grasp> sampleGrasps(const Shape& shape, double maxOpening) {
  std::vector<Grasp> out;
  const Eigen::Vector3d axes[3] = {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
                                   Eigen::Vector3d::UnitZ()};
  switch (shape.type) {
    case Shape::Type::Box: {
      const Eigen::Vector3d h = shape.size / 2;
      for (int a = 0; a < 3; ++a)
        for (int sign : {1, -1}) {
          const Eigen::Vector3d n = sign * axes[a];
          const char* face = a == 2 ? (sign > 0 ? "top" : "bottom") : "side";
          for (int c = 0; c < 3; ++c) {
            if (c == a || shape.size[c] > maxOpening) continue;
            const int t = 3 - a - c;
            const double room = h[t] - 0.03;
            std::vector<double> offsets{0};
            if (room > 0.01) {
              offsets.push_back(room / 2);
              offsets.push_back(-room / 2);
            }
            for (double off : offsets)
              for (int flip : {1, -1}) {
                Eigen::Vector3d p = n * (h[a] - graspDepth(h[a])) + off * axes[t];
                out.push_back({-1, toolFrame(p, -n, flip * axes[c]), face});
              }
          }
        }
      break;
    }
    case Shape::Type::Cylinder: {
      if (2 * shape.radius > maxOpening) break;
      const double r = shape.radius, hl = shape.length / 2;
      const double room = hl - 0.03;
      std::vector<double> heights{0};
      if (room > 0.01) {
        heights.push_back(room / 2);
        heights.push_back(-room / 2);
      }
      for (int k = 0; k < 8; ++k) {
        const double ang = k * kPi / 4;
        const Eigen::Vector3d n(std::cos(ang), std::sin(ang), 0);
        const Eigen::Vector3d c(-std::sin(ang), std::cos(ang), 0);
        for (double z : heights)
          out.push_back({-1, toolFrame(n * (r - graspDepth(r)) + z * axes[2], -n, c), "side"});
      }
      for (int sign : {1, -1})
        for (int k = 0; k < 4; ++k) {
          const double ang = k * kPi / 4;
          const Eigen::Vector3d n = sign * axes[2];
          out.push_back({-1,
                         toolFrame(n * (hl - graspDepth(hl)), -n,
                                   Eigen::Vector3d(std::cos(ang), std::sin(ang), 0)),
                         sign > 0 ? "top" : "bottom"});
        }
      break;
    }
    case Shape::Type::Sphere: {
      if (2 * shape.radius > maxOpening) break;
      std::vector<Eigen::Vector3d> dirs;
      for (int a = 0; a < 3; ++a) {
        dirs.push_back(axes[a]);
        dirs.push_back(-axes[a]);
      }
      for (int c = 0; c < 8; ++c)
        dirs.push_back(
            Eigen::Vector3d((c & 1) ? 1 : -1, (c & 2) ? 1 : -1, (c & 4) ? 1 : -1).normalized());
      for (const auto& n : dirs) {
        // Any closing axis across the approach; two of them.
        Eigen::Vector3d c = n.unitOrthogonal();
        const double r = shape.radius;
        const Eigen::Vector3d p = n * (r - graspDepth(r));
        const char* label = n.z() > 0.9 ? "top" : (n.z() < -0.9 ? "bottom" : "side");
        out.push_back({-1, toolFrame(p, -n, c), label});
        out.push_back({-1, toolFrame(p, -n, n.cross(c)), label});
      }
      break;
    }
  }
  return out;
}

std::vector<Eigen::Isometry3d> samplePlacements(const GeometricWorld& world, int object,
                                                int support, int count, uint64_t seed) {
  const Object& o = world.object(object);
  const Support& s = world.supports().at(size_t(support));
  const Object& f = world.object(s.furniture);
  // Resting orientations (object -> "upright" frame) with their down half-height.
  std::vector<Eigen::Matrix3d> rests;
  auto rot = [](const Eigen::Vector3d& axis, double a) {
    return Eigen::AngleAxisd(a, axis).toRotationMatrix();
  };
  switch (o.shape.type) {
    case Shape::Type::Box:
      rests = {Eigen::Matrix3d::Identity(),
               rot(Eigen::Vector3d::UnitX(), kPi),
               rot(Eigen::Vector3d::UnitX(), kPi / 2),
               rot(Eigen::Vector3d::UnitX(), -kPi / 2),
               rot(Eigen::Vector3d::UnitY(), kPi / 2),
               rot(Eigen::Vector3d::UnitY(), -kPi / 2)};
      break;
    case Shape::Type::Cylinder:
      rests = {Eigen::Matrix3d::Identity(), rot(Eigen::Vector3d::UnitX(), kPi)};
      break;
    case Shape::Type::Sphere:
      rests = {Eigen::Matrix3d::Identity()};
      break;
  }
  // The most stable first: the lowest resting height (a book flat, not on its edge).
  const Eigen::Vector3d he = o.shape.halfExtents();
  auto height = [&](const Eigen::Matrix3d& r) { return (r.row(2).cwiseAbs() * he)(0); };
  std::stable_sort(rests.begin(), rests.end(),
                   [&](const Eigen::Matrix3d& x, const Eigen::Matrix3d& y) {
                     return height(x) < height(y) - 1e-12;
                   });
  Rng rng(seed * 0xD1B54A32D192ED03ull + uint64_t(object) * 131 + uint64_t(support));
  std::vector<Eigen::Isometry3d> out;
  for (int i = 0; i < count * 4 && int(out.size()) < count; ++i) {
    // Two thirds of the samples on the preferred faces.
    size_t k = i % 3 != 2 || rests.size() < 3 ? size_t(i % std::min<size_t>(2, rests.size()))
                                              : 2 + size_t(rng.next() % (rests.size() - 2));
    const double yaw = rng.uniform(-kPi, kPi);
    const Eigen::Matrix3d r = rot(Eigen::Vector3d::UnitZ(), yaw) * rests[k];
    // The object's extent in the support's frame.
    Eigen::Vector3d ext = Eigen::Vector3d::Zero();
    const Eigen::Vector3d h = o.shape.halfExtents();
    for (int c = 0; c < 8; ++c) {
      Eigen::Vector3d corner((c & 1) ? h.x() : -h.x(), (c & 2) ? h.y() : -h.y(),
                             (c & 4) ? h.z() : -h.z());
      ext = ext.cwiseMax((r * corner).cwiseAbs());
    }
    const Eigen::Vector2d lo = s.min + ext.head<2>(), hi = s.max - ext.head<2>();
    if (!(lo.array() <= hi.array()).all()) continue;  // does not fit this way
    Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
    local.linear() = r;
    local.translation() =
        Eigen::Vector3d(rng.uniform(lo.x(), hi.x()), rng.uniform(lo.y(), hi.y()),
                        s.z + ext.z() + 0.0005);  // 0.5 mm above: resting, not touching
    out.push_back(f.pose * local);
  }
  return out;
}

void applyChanges(GeometricWorld& world, const std::vector<WorldChange>& changes) {
  for (const auto& c : changes) {
    switch (c.kind) {
      case WorldChange::Kind::Base:
        world.setBase(c.agent, c.base);
        break;
      case WorldChange::Kind::Joints:
        world.setJoints(c.agent, c.joints);
        break;
      case WorldChange::Kind::Hold:
        world.attach(c.object, c.agent, c.link, c.pose);
        break;
      case WorldChange::Kind::Place:
        world.detach(c.object);
        world.setObjectPose(c.object, c.pose);
        break;
    }
  }
}

nlohmann::json TaskResult::toJson(const GeometricWorld& world) const {
  nlohmann::json j;
  j["task"] = task;
  j["ok"] = ok;
  if (!ok) j["reason"] = reason;
  j["candidate"] = candidate;
  j["candidates"] = candidates;
  auto graspJson = [&](const Grasp& g, int agent) {
    nlohmann::json gj;
    if (agent >= 0 && g.effector >= 0)
      gj["effector"] = world.agent(agent).effectors[size_t(g.effector)].name;
    gj["label"] = g.label;
    gj["tool_in_object"] = poseJson(g.objectToTool);
    return gj;
  };
  int agent = -1, other = -1;
  for (const auto& m : motions) {
    if (agent < 0) agent = m.agent;
    if (m.agent != agent && other < 0) other = m.agent;
  }
  for (const auto& c : changes)
    if (c.kind == WorldChange::Kind::Hold) other = c.agent;
  if (grasp) j["grasp"] = graspJson(*grasp, agent);
  if (otherGrasp) j["other_grasp"] = graspJson(*otherGrasp, other);
  if (objectPose) j["object_pose"] = poseJson(*objectPose);
  if (!basePath.empty()) {
    nlohmann::json p = nlohmann::json::array();
    auto r = [](double v) { return std::round(v * 1e4) / 1e4; };
    for (const auto& b : basePath) p.push_back({r(b.x), r(b.y), r(b.theta)});
    j["base_path"] = p;
  }
  if (!motions.empty()) {
    nlohmann::json m = nlohmann::json::array();
    for (const auto& path : motions) m.push_back(path.toJson(world));
    j["motions"] = m;
  }
  j["ms"] = std::round(seconds * 1e6) / 1e3;
  return j;
}

// ------------------------------------------------------------------ tasks

TaskResult pickTask(GeometricWorld& world, int agent, int object, const TaskOptions& o) {
  const auto t0 = Clock::now();
  // Bit for bit: checks move the arms and what they hold (FK rounds held poses).
  TaskGuard guard(world);
  TaskResult r = begin("pick");
  const Agent& a = world.agent(agent);
  const Object& obj = world.object(object);
  if (!obj.movable) return fail(r, t0, "'" + obj.name + "' is furniture, not a movable object");
  if (obj.heldBy)
    return fail(r, t0,
                "'" + obj.name + "' is held by '" + world.agent(obj.heldBy->agent).name + "'");
  if (a.effectors.empty()) return fail(r, t0, "'" + a.name + "' has no end effector");
  world.collision().syncOccupancy();
  const Eigen::Vector3d toObject = obj.pose.translation() - Eigen::Vector3d(a.base.x, a.base.y, 0);
  // From above and from the agent's side: top grasps first, then those facing the agent.
  Eigen::Vector3d preferred(toObject.x(), toObject.y(),
                            -2 * std::hypot(toObject.x(), toObject.y()));
  preferred.normalize();
  auto grasps = orderedGrasps(world, agent, object, o.effector, preferred, o.seed);
  r.candidates = int(grasps.size());
  if (grasps.empty())
    return fail(r, t0,
                "no grasp of '" + obj.name + "' (" + toString(obj.shape.type) +
                    ") fits the hands of '" + a.name + "'");
  auto attempt = [&](int i, Failures& failures) {
    const Grasp& g = grasps[size_t(i)].grasp;
    const int eff = g.effector;
    const uint64_t seed = o.seed * 1000003ull + uint64_t(i) * 17;
    const Eigen::Isometry3d grasp = obj.pose * g.objectToTool;
    const Eigen::Isometry3d pre = grasp * along(-o.approachDistance, 0, 0);
    const Eigen::VectorXd q0 = chainJoints(world, agent, eff);
    IkTry atGrasp = solveFor(world, agent, eff, grasp, q0, o.ik, seed, object);
    if (!atGrasp.ok) {
      failures.add(
          atGrasp.why.rfind("in collision", 0) == 0 ? "grasps in collision" : "grasps out of reach",
          atGrasp.why);
      return false;
    }
    IkTry atPre = solveFor(world, agent, eff, pre, atGrasp.q, o.ik, seed + 1, -1);
    if (!atPre.ok) {
      failures.add(
          "pre-grasps " + std::string(atPre.why.rfind("in collision", 0) == 0 ? "in collision"
                                                                              : "out of reach"),
          atPre.why);
      return false;
    }
    r.motions.clear();
    std::string why;
    if (o.planMotions &&
        (!motion(world, agent, eff, q0, atPre.q, "reach", o, uint32_t(i) * 4 + 1, r, why) ||
         !segment(world, agent, eff, atPre.q, atGrasp.q, "approach", object, r, why))) {
      failures.add("grasps without motion", why);
      return false;
    }
    // Grasp: from here on the object moves with the hand.
    Scratch scratch(world);
    world.setJoints(agent, withChain(world, agent, eff, atGrasp.q));
    const int tip = a.effectors[size_t(eff)].chain.tipLink();
    world.attach(object, agent, tip);
    const Eigen::Isometry3d linkToObject = world.object(object).heldBy->linkToObject;
    const Eigen::Isometry3d lift = along(0, 0, o.liftHeight) * grasp;
    IkTry atLift = solveFor(world, agent, eff, lift, atGrasp.q, o.ik, seed + 2, -1);
    if (!atLift.ok) {
      failures.add("grasps without lift", atLift.why);
      return false;
    }
    const Eigen::VectorXd carry = carryJoints(world, agent, eff, atLift.q);
    if (o.planMotions) {
      if (!segment(world, agent, eff, atGrasp.q, atLift.q, "lift", -1, r, why) ||
          (carry != atLift.q &&
           !motion(world, agent, eff, atLift.q, carry, "carry", o, uint32_t(i) * 4 + 2, r, why))) {
        failures.add("grasps without motion", why);
        return false;
      }
    } else if (!armStateValid(world, agent, eff, carry, -1, &why)) {
      failures.add("grasps with the carry posture in collision", why);
      return false;
    }
    r.grasp = g;
    r.changes = {holdChange(agent, object, tip, linkToObject),
                 jointsChange(agent, withChain(world, agent, eff, carry))};
    return true;
  };
  return tryCandidates(r, t0, o, attempt,
                       cannot("'" + a.name + "' cannot pick '" + obj.name + "'", "grasp"));
}

TaskResult placeTask(GeometricWorld& world, int agent, int object, int support,
                     const TaskOptions& o) {
  const auto t0 = Clock::now();
  // Bit for bit: checks move the arms and what they hold (FK rounds held poses).
  TaskGuard guard(world);
  TaskResult r = begin("place");
  const Agent& a = world.agent(agent);
  const Object& obj = world.object(object);
  const int eff = heldOrFail(world, agent, object, r, t0);
  if (eff < 0) return r;
  world.collision().syncOccupancy();
  // Twice the samples, without those the hand would have to reach from below (a book held
  // from the top cannot be put down upside down).
  TaskOptions more = o;
  more.placementSamples = 2 * o.placementSamples;
  std::vector<std::pair<int, Eigen::Isometry3d>> candidates;
  {
    const Eigen::Matrix3d toolInObject = heldObjectToTool(world, agent, eff, object).linear();
    for (const auto& c : placements(world, object, support, more))
      if ((c.second.linear() * toolInObject.col(0)).z() <= 0.5) candidates.push_back(c);
    if (candidates.size() > size_t(o.placementSamples))
      candidates.resize(size_t(o.placementSamples));
  }
  // Nearest to the arm and most stable first (a flat book before one on its edge).
  const Eigen::Vector3d center = reachCenter(world, agent, eff);
  auto key = [&](const std::pair<int, Eigen::Isometry3d>& c) {
    const Support& s = world.supports()[size_t(c.first)];
    const double top = (world.object(s.furniture).pose * Eigen::Vector3d(0, 0, s.z)).z();
    return (c.second.translation() - center).norm() + 2 * (c.second.translation().z() - top);
  };
  std::stable_sort(candidates.begin(), candidates.end(),
                   [&](const auto& x, const auto& y) { return key(x) < key(y); });
  r.candidates = int(candidates.size());
  if (candidates.empty()) return fail(r, t0, "'" + obj.name + "' does not fit on the support");
  auto attempt = [&](int i, Failures& failures) {
    r.motions.clear();
    return placeAt(world, agent, eff, object, candidates[size_t(i)].second, o, uint32_t(i), r,
                   failures);
  };
  return tryCandidates(r, t0, o, attempt,
                       cannot("'" + a.name + "' cannot place '" + obj.name + "'", "placement"));
}

TaskResult makeAccessibleTask(GeometricWorld& world, int agent, int object, int target, int support,
                              const TaskOptions& o) {
  const auto t0 = Clock::now();
  // Bit for bit: checks move the arms and what they hold (FK rounds held poses).
  TaskGuard guard(world);
  TaskResult r = begin("makeAccessible");
  const Agent& a = world.agent(agent);
  const Agent& t = world.agent(target);
  const Object& obj = world.object(object);
  const int eff = heldOrFail(world, agent, object, r, t0);
  if (eff < 0) return r;
  world.collision().syncOccupancy();
  // Nearest to the target first (those are the ones it can reach), then to the agent's arm.
  const Eigen::Vector3d center = reachCenter(world, agent, eff);
  std::vector<std::pair<double, Eigen::Isometry3d>> candidates;
  for (const auto& [s, p] : placements(world, object, support, o)) {
    const double d = (p.translation().head<2>() - Eigen::Vector2d(t.base.x, t.base.y)).norm();
    candidates.emplace_back(d + 0.5 * (p.translation() - center).norm(), p);
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const auto& x, const auto& y) { return x.first < y.first; });
  r.candidates = int(candidates.size());
  if (candidates.empty()) return fail(r, t0, "'" + obj.name + "' does not fit on the support");
  auto attempt = [&](int i, Failures& failures) {
    const Eigen::Isometry3d& P = candidates[size_t(i)].second;
    // Can the target grasp it there? The object is put there for the check.
    Grasp g;
    std::string why;
    bool reachable;
    {
      Scratch scratch(world);
      world.detach(object);
      world.setObjectPose(object, P);
      reachable = graspable(world, target, object, o, o.seed + uint64_t(i), &g, nullptr, &why, 12);
    }
    if (!reachable) {
      failures.add("placements out of the target's reach", why);
      return false;
    }
    r.motions.clear();
    if (!placeAt(world, agent, eff, object, P, o, uint32_t(i), r, failures)) return false;
    r.otherGrasp = g;
    return true;
  };
  return tryCandidates(
      r, t0, o, attempt,
      cannot("'" + a.name + "' cannot make '" + obj.name + "' accessible to '" + t.name + "'",
             "placement"));
}

TaskResult giveTask(GeometricWorld& world, int giver, int object, int receiver,
                    const TaskOptions& o) {
  const auto t0 = Clock::now();
  // Bit for bit: checks move the arms and what they hold (FK rounds held poses).
  TaskGuard guard(world);
  TaskResult r = begin("give");
  const Agent& a = world.agent(giver);
  const Agent& b = world.agent(receiver);
  const Object& obj = world.object(object);
  const int eff = heldOrFail(world, giver, object, r, t0);
  if (eff < 0) return r;
  if (giver == receiver) return fail(r, t0, "'" + a.name + "' cannot give to itself");
  if (b.effectors.empty()) return fail(r, t0, "'" + b.name + "' has no end effector");
  world.collision().syncOccupancy();
  const Eigen::Vector2d ga(a.base.x, a.base.y), gb(b.base.x, b.base.y);
  const double distance = (gb - ga).norm();
  const KinematicChain& giverChain = a.effectors[size_t(eff)].chain;
  double receiverReach = 0;
  for (const auto& e : b.effectors) receiverReach = std::max(receiverReach, e.chain.maxReach());
  if (distance > giverChain.maxReach() + receiverReach + 0.6)
    return fail(r, t0,
                "'" + a.name + "' and '" + b.name + "' are " + fmt(distance) +
                    " m apart, out of each other's reach");
  const Eigen::Vector2d dir =
      distance > 1e-9 ? Eigen::Vector2d((gb - ga) / distance) : Eigen::Vector2d(1, 0);
  // A robot giver that does not face the receiver turns on the spot first (when it can): with
  // the receiver behind or beside it, no hand-over point is in both arms' reach.
  std::optional<Pose2> turned;
  {
    // Facing it, or nearly (the arm may hit something on the way): the short way round, then
    // the long way; where it stands, or a step or two towards the receiver (a square base
    // turning next to a wall hits it with its corners).
    const Pose2 from = a.base;
    const double facing = std::atan2(dir.y(), dir.x());
    // Farther than 1.1 m: it steps closer too (the region it stopped in may be large).
    const double need = std::clamp(distance - 1.1, 0.0, 0.4);
    // (Humans are left as they stand: the shipped human holds things close to its torso, which
    // turning would not keep clear, and people turn by themselves.)
    bool done = a.kind == "human" || (need == 0 && std::abs(wrapAngle(facing - from.theta)) <= 0.6);
    for (double step : {need, need + 0.1, need + 0.2}) {
      if (done) break;
      const Pose2 moved{from.x + step * dir.x(), from.y + step * dir.y(), from.theta};
      for (double offset : {0.0, 0.35, -0.35, 0.7, -0.7}) {
        double delta = wrapAngle(facing + offset - from.theta);
        if (std::abs(delta) <= 0.6) delta = 0;  // facing it well enough: no turn
        const Pose2 to{moved.x, moved.y, wrapAngle(from.theta + delta)};
        const double back = delta > 0 ? delta - 2 * kPi : delta + 2 * kPi;
        const Pose2 via{moved.x, moved.y, wrapAngle(from.theta + back / 2)};
        std::vector<Pose2> start = {from};
        if (step > 0) start.push_back(moved);
        for (const auto& turn : {std::vector<Pose2>{to}, std::vector<Pose2>{via, to}}) {
          std::vector<Pose2> path = start;
          path.insert(path.end(), turn.begin(), turn.end());
          if (!basePathValid(world, giver, path, 0.02, nullptr, nullptr, /*usePosture=*/false))
            continue;
          world.setBase(giver, to);
          turned = to;
          r.basePath = path;
          done = true;
          break;
        }
        if (done) break;
      }
    }
  }
  // Hand-over poses: points in both arms' reach (the giver's arm and any of the receiver's),
  // at 0.8 to 1.4 m, the object as it is held now turned about the vertical by a little; the
  // nearest to the middle of the two reach centres first.
  const Eigen::Vector3d giverCenter = reachCenter(world, giver, eff);
  std::vector<Eigen::Vector3d> receiverCenters;
  for (size_t e = 0; e < b.effectors.size(); ++e)
    receiverCenters.push_back(reachCenter(world, receiver, int(e)));
  Rng rng(o.seed * 0xA24BAED4963EE407ull + uint64_t(object));
  std::vector<std::pair<double, Eigen::Isometry3d>> scored;
  for (int tries = 0; tries < o.handoverSamples * 30 && int(scored.size()) < o.handoverSamples;
       ++tries) {
    // In the smaller of the two arms' reach balls (the giver's or one of the receiver's),
    // then checked against the other.
    const size_t e = size_t(tries) % receiverCenters.size();
    const double rg = 0.85 * giverChain.maxReach(), rr = 0.85 * b.effectors[e].chain.maxReach();
    const bool inGiver = rg < rr;
    const double r = inGiver ? rg : rr;
    Eigen::Vector3d p(rng.uniform(-r, r), rng.uniform(-r, r), rng.uniform(-r, r));
    if (p.norm() > r) continue;
    p += inGiver ? giverCenter : receiverCenters[e];
    if (p.z() < 0.8 || p.z() > 1.45) continue;
    if ((p - (inGiver ? receiverCenters[e] : giverCenter)).norm() > (inGiver ? rr : rg)) continue;
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() =
        Eigen::AngleAxisd(rng.uniform(-0.4, 0.4), Eigen::Vector3d::UnitZ()).toRotationMatrix() *
        obj.pose.linear();
    pose.translation() = p;
    const Eigen::Vector3d middle = (giverCenter + receiverCenters[0]) / 2;
    scored.emplace_back((p - middle).norm(), pose);
  }
  std::stable_sort(scored.begin(), scored.end(),
                   [](const auto& x, const auto& y) { return x.first < y.first; });
  std::vector<Eigen::Isometry3d> poses;
  for (const auto& s : scored) poses.push_back(s.second);
  if (poses.empty())
    return fail(r, t0, "no point is in the reach of both '" + a.name + "' and '" + b.name + "'");
  r.candidates = int(poses.size());
  const Eigen::Isometry3d objectToTool = heldObjectToTool(world, giver, eff, object);
  auto attempt = [&](int i, Failures& failures) {
    const Eigen::Isometry3d& P = poses[size_t(i)];
    const uint64_t seed = o.seed * 1000003ull + uint64_t(i) * 31;
    const Eigen::VectorXd qa0 = chainJoints(world, giver, eff);
    IkTry giverIk = solveFor(world, giver, eff, P * objectToTool, qa0, o.ik, seed, -1);
    if (!giverIk.ok) {
      failures.add("hand-over poses out of the giver's reach", giverIk.why);
      return false;
    }
    r.motions.clear();
    std::string why;
    if (o.planMotions &&
        !motion(world, giver, eff, qa0, giverIk.q, "reach", o, uint32_t(i) * 8 + 1, r, why)) {
      failures.add("hand-over poses without the giver's motion", why);
      return false;
    }
    Scratch scratch(world);
    world.setJoints(giver, withChain(world, giver, eff, giverIk.q));
    // The receiver's grasp of the object where the giver holds it, from its own side.
    Eigen::Vector3d preferred(-dir.x(), -dir.y(), 0);
    auto grasps = orderedGrasps(world, receiver, object, -1, preferred, seed);
    int graspTries = 0;
    for (const auto& gc : grasps) {
      if (gc.score < 0.2 || ++graspTries > 12) break;
      const int beff = gc.grasp.effector;
      const Eigen::Isometry3d grasp = P * gc.grasp.objectToTool;
      const Eigen::VectorXd qb0 = chainJoints(world, receiver, beff);
      IkTry recvIk =
          solveFor(world, receiver, beff, grasp, qb0, o.ik, seed + 7 + graspTries, object);
      if (!recvIk.ok) {
        why = "receiver's grasp " + recvIk.why;
        continue;
      }
      IkTry recvPre = solveFor(world, receiver, beff, grasp * along(-o.approachDistance, 0, 0),
                               recvIk.q, o.ik, seed + 8 + graspTries, -1);
      if (!recvPre.ok) {
        why = "receiver's pre-grasp " + recvPre.why;
        continue;
      }
      const size_t keep = r.motions.size();
      if (o.planMotions &&
          (!motion(world, receiver, beff, qb0, recvPre.q, "receive", o, uint32_t(i) * 8 + 2, r,
                   why) ||
           !segment(world, receiver, beff, recvPre.q, recvIk.q, "approach", object, r, why))) {
        r.motions.resize(keep);
        continue;
      }
      // Transfer, then both arms back: the giver to its carry posture, the receiver to where
      // it was, holding the object.
      Scratch transfer(world);
      world.setJoints(receiver, withChain(world, receiver, beff, recvIk.q));
      world.detach(object);
      const int tip = b.effectors[size_t(beff)].chain.tipLink();
      world.attach(object, receiver, tip);
      const Eigen::Isometry3d linkToObject = world.object(object).heldBy->linkToObject;
      const Eigen::VectorXd carry = postureJoints(world, giver, eff);
      const Eigen::VectorXd receiverRest = carryJoints(world, receiver, beff, recvIk.q);
      const Eigen::VectorXd giverRetreat = [&] {
        IkTry back =
            solveFor(world, giver, eff, P * objectToTool * along(-o.approachDistance, 0, 0),
                     giverIk.q, o.ik, seed + 9, -1);
        return back.ok ? back.q : Eigen::VectorXd();
      }();
      if (giverRetreat.size() == 0) {
        why = "the giver cannot back off after the hand-over";
        r.motions.resize(keep);
        continue;
      }
      if (o.planMotions &&
          (!segment(world, giver, eff, giverIk.q, giverRetreat, "release", object, r, why) ||
           !motion(world, giver, eff, giverRetreat, carry, "carry", o, uint32_t(i) * 8 + 3, r,
                   why))) {
        r.motions.resize(keep);
        continue;
      }
      world.setJoints(giver, withChain(world, giver, eff, carry));
      if (o.planMotions && receiverRest != recvIk.q &&
          !motion(world, receiver, beff, recvIk.q, receiverRest, "take", o, uint32_t(i) * 8 + 4, r,
                  why)) {
        r.motions.resize(keep);
        continue;
      } else if (!o.planMotions && !armStateValid(world, receiver, beff, receiverRest, -1, &why)) {
        continue;
      }
      r.objectPose = P;
      r.grasp = Grasp{eff, objectToTool, "held"};
      r.otherGrasp = gc.grasp;
      r.changes = {holdChange(receiver, object, tip, linkToObject),
                   jointsChange(giver, withChain(world, giver, eff, carry)),
                   jointsChange(receiver, withChain(world, receiver, beff, receiverRest))};
      return true;
    }
    failures.add("hand-over poses the receiver cannot take from", why);
    return false;
  };
  tryCandidates(r, t0, o, attempt,
                cannot("'" + a.name + "' cannot give '" + obj.name + "' to '" + b.name + "'",
                       "hand-over pose"));
  if (!r.ok) {
    r.basePath.clear();
  } else if (turned) {
    WorldChange turn;
    turn.kind = WorldChange::Kind::Base;
    turn.agent = giver;
    turn.base = *turned;
    r.changes.insert(r.changes.begin(), turn);
  }
  return r;
}

TaskResult showTask(GeometricWorld& world, int agent, int object, int viewer,
                    const TaskOptions& o) {
  const auto t0 = Clock::now();
  // Bit for bit: checks move the arms and what they hold (FK rounds held poses).
  TaskGuard guard(world);
  TaskResult r = begin("show");
  const Agent& a = world.agent(agent);
  const Agent& v = world.agent(viewer);
  const Object& obj = world.object(object);
  const int eff = heldOrFail(world, agent, object, r, t0);
  if (eff < 0) return r;
  if (!v.eye) return fail(r, t0, "'" + v.name + "' has no eye in the scene");
  world.collision().syncOccupancy();
  const Eigen::Vector2d pa(a.base.x, a.base.y), pv(v.base.x, v.base.y);
  const double distance = (pv - pa).norm();
  const Eigen::Vector2d dir = distance > 1e-9
                                  ? Eigen::Vector2d((pv - pa) / distance)
                                  : Eigen::Vector2d(std::cos(a.base.theta), std::sin(a.base.theta));
  const Eigen::Vector2d side(-dir.y(), dir.x());
  const double reach = a.effectors[size_t(eff)].chain.maxReach();
  Rng rng(o.seed * 0x9FB21C651E98DF25ull + uint64_t(object));
  std::vector<Eigen::Isometry3d> poses;
  for (int i = 0; i < o.handoverSamples; ++i) {
    const double t = rng.uniform(0.3, 0.8) * std::min(reach, std::max(0.3, distance - 0.3));
    Eigen::Vector2d xy = pa + dir * t + side * rng.uniform(-0.3, 0.3);
    Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
    p.linear() =
        Eigen::AngleAxisd(rng.uniform(-0.5, 0.5), Eigen::Vector3d::UnitZ()).toRotationMatrix() *
        obj.pose.linear();
    p.translation() = Eigen::Vector3d(xy.x(), xy.y(), rng.uniform(1.0, 1.45));
    poses.push_back(p);
  }
  r.candidates = int(poses.size());
  const Eigen::Isometry3d objectToTool = heldObjectToTool(world, agent, eff, object);
  auto attempt = [&](int i, Failures& failures) {
    const Eigen::Isometry3d& P = poses[size_t(i)];
    const Eigen::VectorXd q0 = chainJoints(world, agent, eff);
    IkTry ik = solveFor(world, agent, eff, P * objectToTool, q0, o.ik,
                        o.seed * 1000003ull + uint64_t(i) * 13, -1);
    if (!ik.ok) {
      failures.add("poses out of reach", ik.why);
      return false;
    }
    VisibilityResult seen;
    {
      Scratch scratch(world);
      world.setJoints(agent, withChain(world, agent, eff, ik.q));
      seen = canSee(world, viewer, object, o.visibility);
    }
    if (!seen.visible) {
      failures.add("poses not visible", seen.reason);
      return false;
    }
    r.motions.clear();
    std::string why;
    if (o.planMotions && !motion(world, agent, eff, q0, ik.q, "show", o, uint32_t(i) + 1, r, why)) {
      failures.add("poses without motion", why);
      return false;
    }
    r.objectPose = P;
    r.changes = {jointsChange(agent, withChain(world, agent, eff, ik.q))};
    return true;
  };
  return tryCandidates(
      r, t0, o, attempt,
      cannot("'" + a.name + "' cannot show '" + obj.name + "' to '" + v.name + "'", "pose"));
}

TaskResult reachTask(GeometricWorld& world, int agent, int object, const TaskOptions& o) {
  const auto t0 = Clock::now();
  // Bit for bit: checks move the arms and what they hold (FK rounds held poses).
  TaskGuard guard(world);
  TaskResult r = begin("reach");
  const Object& obj = world.object(object);
  if (obj.heldBy && obj.heldBy->agent == agent) {
    r.candidates = 1;
    r.candidate = 0;
    return succeed(r, t0);
  }
  world.collision().syncOccupancy();
  Grasp g;
  std::string why;
  r.candidates = 1;
  if (!graspable(world, agent, object, o, o.seed, &g, nullptr, &why, o.maxCandidates))
    return fail(r, t0, "'" + world.agent(agent).name + "' cannot reach '" + obj.name + "': " + why);
  r.candidate = 0;
  r.grasp = g;
  return succeed(r, t0);
}

TaskResult navigateTask(GeometricWorld& world, int agent, int location, const TaskOptions& o) {
  const auto t0 = Clock::now();
  TaskResult r = begin("navigate");
  const Location& loc = world.locations().at(size_t(location));
  std::vector<Pose2> goals;
  if (loc.pose) {
    goals.push_back(*loc.pose);
  } else {
    // Candidates: collision-free base poses sampled in the region (seeded).
    Rng rng(o.seed * 7919ull + 17);
    std::string why;
    const int wanted = std::max(1, o.navigate.goalSamples);
    for (int tries = 0; tries < wanted * 40 && int(goals.size()) < wanted; ++tries) {
      Pose2 p{rng.uniform(loc.region.min().x(), loc.region.max().x()),
              rng.uniform(loc.region.min().y(), loc.region.max().y()),
              loc.theta ? *loc.theta : rng.uniform(-kPi, kPi)};
      if (baseValid(world, agent, p, &why, o.navigate.usePosture)) goals.push_back(p);
    }
    if (goals.empty())
      return fail(r, t0,
                  "no collision-free base pose in region '" + loc.name + "' (e.g. " + why + ")");
  }
  r.candidates = int(goals.size());
  std::string last;
  auto attempt = [&](int i, Failures&) {
    NavigateOptions no = o.navigate;
    no.seed = o.seed + uint32_t(i);
    NavigateResult n = navigate(world, agent, goals[size_t(i)], no);
    if (!n.ok) {
      last = n.reason;
      // A pose goal the planner cannot reach: other seeds rarely help, and the region's other
      // goals are other candidates.
      return false;
    }
    r.basePath = n.path;
    r.checks = n.checks;
    WorldChange base;
    base.kind = WorldChange::Kind::Base;
    base.agent = agent;
    base.base = n.path.back();
    r.changes = {base};
    if (o.navigate.usePosture)
      r.changes.push_back(jointsChange(agent, world.agent(agent).navigationPosture));
    return true;
  };
  // The reason is the last candidate's: the planner's own.
  return tryCandidates(r, t0, o, attempt, [&](const Failures&, int) {
    return "'" + world.agent(agent).name + "' cannot navigate to '" + loc.name + "': " + last;
  });
}

}  // namespace hatp::gtp
