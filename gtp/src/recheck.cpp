#include "hatp/gtp/recheck.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>

#include "hatp/gtp/motion.hpp"
#include "hatp/gtp/navigation.hpp"
#include "hatp/gtp/visibility.hpp"

namespace hatp::gtp {

namespace {

using Clock = std::chrono::steady_clock;

// Puts the world back when done.
class Restore {
 public:
  explicit Restore(GeometricWorld& world) : world_(world), saved_(world.snapshot()) {}
  ~Restore() { world_.restore(saved_); }

 private:
  GeometricWorld& world_;
  GeometricSnapshot saved_;
};

Eigen::AlignedBox3d agentBounds(const GeometricWorld& world, int agent) {
  Eigen::AlignedBox3d b;
  for (const auto& lb : world.agent(agent).bodies) b.extend(world.collision().bounds(lb.body));
  for (const auto& o : world.objects())
    if (o.heldBy && o.heldBy->agent == agent) b.extend(world.collision().bounds(o.body));
  return b;
}

Eigen::AlignedBox3d objectBounds(const GeometricWorld& world, int object) {
  return world.collision().bounds(world.object(object).body);
}

Eigen::AlignedBox3d padded(Eigen::AlignedBox3d b, double pad) {
  if (b.isEmpty()) return b;
  b.min() -= Eigen::Vector3d::Constant(pad);
  b.max() += Eigen::Vector3d::Constant(pad);
  return b;
}

std::string fmt(double v, int digits = 2) {
  char b[32];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

std::string str(const Eigen::Vector3d& p) {
  return "(" + fmt(p.x()) + ", " + fmt(p.y()) + ", " + fmt(p.z()) + ")";
}

std::string describe(const std::vector<Obstacle>& obstacles) {
  std::string out;
  for (size_t i = 0; i < obstacles.size() && i < 3; ++i) {
    const Obstacle& o = obstacles[i];
    out += (i ? "; " : "") + o.body;
    if (!o.voxels.empty())
      out += " (" + std::to_string(o.voxels.size()) +
             (o.voxels.size() == 1 ? " voxel" : " voxels") + ", e.g. " +
             str(o.voxels.front().center) + ")";
    else
      out += " at " + str(o.point);
  }
  if (obstacles.size() > 3) out += "; and " + std::to_string(obstacles.size() - 3) + " more";
  return out;
}

// The footprint of the agent in its navigation posture (and what it holds), relative to its base:
// the xy radius about the base and the z range.
struct Footprint {
  double radius = 0;
  double zmin = 0, zmax = 0;
};

Footprint footprint(GeometricWorld& world, int agent) {
  Restore restore(world);
  const Agent& a = world.agent(agent);
  world.setJoints(agent, a.navigationPosture);
  const Eigen::AlignedBox3d b = agentBounds(world, agent);
  Footprint f;
  f.zmin = b.min().z();
  f.zmax = b.max().z();
  for (int c = 0; c < 4; ++c) {
    const double x = (c & 1) ? b.max().x() : b.min().x(), y = (c & 2) ? b.max().y() : b.min().y();
    f.radius = std::max(f.radius, std::hypot(x - a.base.x, y - a.base.y));
  }
  return f;
}

// The stored step's own volume in the world as it is before the step.
void computeVolume(GeometricWorld& world, StoredSolution& s) {
  SweptVolume& v = s.volume;
  v.boxes.clear();
  const TaskResult& t = s.task;
  if (!t.basePath.empty() && !s.agents.empty()) {
    const int agent = s.agents.front();
    const Footprint f = footprint(world, agent);
    for (size_t i = 0; i + 1 < t.basePath.size() || (i == 0 && t.basePath.size() == 1); ++i) {
      const Pose2& a = t.basePath[i];
      const Pose2& b = t.basePath[std::min(i + 1, t.basePath.size() - 1)];
      v.boxes.emplace_back(
          Eigen::Vector3d(std::min(a.x, b.x) - f.radius, std::min(a.y, b.y) - f.radius, f.zmin),
          Eigen::Vector3d(std::max(a.x, b.x) + f.radius, std::max(a.y, b.y) + f.radius, f.zmax));
    }
  }
  for (const ArmPath& m : t.motions) {
    if (m.waypoints.empty()) continue;
    Restore restore(world);
    applyChanges(world, m.context);
    const KinematicChain& chain = world.agent(m.agent).effectors.at(size_t(m.effector)).chain;
    Eigen::VectorXd full = world.agent(m.agent).joints;
    Eigen::AlignedBox3d box;
    auto at = [&](const Eigen::VectorXd& q) {
      chain.insert(q, full);
      world.setJoints(m.agent, full);
      box.extend(agentBounds(world, m.agent));
    };
    at(m.waypoints.front());
    // Sampled every 0.1 rad; a link point moves at most ~10 cm between samples: padded by that.
    for (size_t i = 1; i < m.waypoints.size(); ++i) {
      const Eigen::VectorXd& a = m.waypoints[i - 1];
      const Eigen::VectorXd& b = m.waypoints[i];
      const int steps = std::max(1, int(std::ceil((a - b).cwiseAbs().maxCoeff() / 0.1)));
      for (int k = 1; k <= steps; ++k) at(a + (double(k) / steps) * (b - a));
    }
    v.boxes.push_back(padded(box, 0.1));
  }
  for (const WorldChange& c : t.changes)
    if (c.kind == WorldChange::Kind::Place) {
      Restore restore(world);
      world.detach(c.object);
      world.setObjectPose(c.object, c.pose);
      v.boxes.push_back(padded(objectBounds(world, c.object), 0.02));
    }
  if (t.task == "see" && s.agents.size() == 1 && s.objects.size() == 1 &&
      world.agent(s.agents[0]).eye) {
    Eigen::AlignedBox3d b = objectBounds(world, s.objects[0]);
    b.extend(world.eyePosition(s.agents[0]));
    v.boxes.push_back(b);
  }
  if (t.task == "reach" && !s.agents.empty()) {
    const int agent = s.agents.front();
    for (size_t e = 0; e < world.agent(agent).effectors.size(); ++e) {
      const KinematicChain& chain = world.agent(agent).effectors[e].chain;
      const Eigen::Vector3d c = world.chainBasePose(agent, int(e)) * chain.reachCenter();
      const double r = chain.maxReach() + 0.1;
      v.boxes.emplace_back(c - Eigen::Vector3d::Constant(r), c + Eigen::Vector3d::Constant(r));
    }
  }
  v.bounds = Eigen::AlignedBox3d();
  for (const auto& b : v.boxes) v.bounds.extend(b);
}

void computeAnchors(const GeometricWorld& world, StoredSolution& s) {
  s.anchorBases.clear();
  s.anchorPoses.clear();
  s.anchorHolds.clear();
  for (int a : s.agents) s.anchorBases.emplace_back(a, world.agent(a).base);
  for (int o : s.objects) {
    const Object& obj = world.object(o);
    if (obj.heldBy)
      s.anchorHolds.emplace_back(o, obj.heldBy->agent);
    else
      s.anchorPoses.emplace_back(o, obj.pose);
  }
}

bool contains(const std::vector<int>& v, int x) {
  return std::find(v.begin(), v.end(), x) != v.end();
}

// The anchors against the world as it is: "" when they hold.
std::string anchorsMoved(const GeometricWorld& world, const StoredSolution& s) {
  for (const auto& [a, base] : s.anchorBases) {
    const Pose2& now = world.agent(a).base;
    if (std::hypot(now.x - base.x, now.y - base.y) > 0.01 ||
        std::abs(wrapAngle(now.theta - base.theta)) > 0.02)
      return "'" + world.agent(a).name + "' is not where the solution starts (at (" + fmt(now.x) +
             ", " + fmt(now.y) + ", " + fmt(now.theta) + "), not (" + fmt(base.x) + ", " +
             fmt(base.y) + ", " + fmt(base.theta) + "))";
  }
  for (const auto& [o, pose] : s.anchorPoses) {
    const Object& obj = world.object(o);
    if (obj.heldBy)
      return "'" + obj.name + "' is held by '" + world.agent(obj.heldBy->agent).name + "'";
    if ((obj.pose.translation() - pose.translation()).norm() > 0.005 ||
        Eigen::AngleAxisd(obj.pose.linear().transpose() * pose.linear()).angle() > 0.02)
      return "'" + obj.name + "' moved from " + str(pose.translation()) + " to " +
             str(obj.pose.translation());
  }
  for (const auto& [o, agent] : s.anchorHolds) {
    const Object& obj = world.object(o);
    if (!obj.heldBy || obj.heldBy->agent != agent)
      return "'" + obj.name + "' is no longer held by '" + world.agent(agent).name + "'";
  }
  return "";
}

// Re-checks one step in the world as it is before it; false with the verdict filled.
bool checkStep(GeometricWorld& world, const StoredSolution& s, const RecheckOptions& o,
               StepVerdict& v) {
  auto broken = [&](std::string part, std::string why, std::vector<Obstacle> obstacles = {}) {
    v.part = std::move(part);
    v.obstacles = std::move(obstacles);
    v.reason = s.label + ": " + v.part + " " + why;
    if (!v.obstacles.empty()) v.reason += " with " + describe(v.obstacles);
    return false;
  };
  if (std::string moved = anchorsMoved(world, s); !moved.empty())
    return broken("anchor", "no longer holds: " + moved);
  const TaskResult& t = s.task;
  world.collision().syncOccupancy();
  if (!t.basePath.empty() && !s.agents.empty()) {
    CollisionReport report;
    Pose2 where;
    const int agent = s.agents.front();
    // A navigation holds the navigation posture; a give turns the giver as it stands.
    if (!basePathValid(world, agent, t.basePath, o.pathResolution, &report, &where,
                       /*usePosture=*/t.task == "navigate"))
      return broken("base path",
                    "at (" + fmt(where.x) + ", " + fmt(where.y) + ", " + fmt(where.theta) +
                        ") is in collision",
                    obstaclesOf(world.collision(), report, agent));
  }
  for (const ArmPath& m : t.motions) {
    Restore restore(world);
    applyChanges(world, m.context);
    CollisionReport report;
    const double res = m.planned ? o.armResolution : std::min(o.armResolution, 0.02);
    if (!armPathValid(world, m, res, &report)) {
      // Self-collisions are the solution's own business: only other bodies are obstacles.
      return broken(m.label + " motion of '" + world.agent(m.agent).name + "'", "is in collision",
                    obstaclesOf(world.collision(), report, m.agent));
    }
  }
  for (const WorldChange& c : t.changes) {
    if (c.kind != WorldChange::Kind::Place) continue;
    const Object& obj = world.object(c.object);
    CollisionQuery probe;
    probe.ignore = {obj.body};
    for (int a : s.agents) probe.ignoreAgent = a;  // the placing hand rests on it
    probe.allContacts = true;
    CollisionReport report;
    if (world.collision().checkShape(obj.shape, c.pose, probe, &report))
      return broken("placement of '" + obj.name + "'", "is in collision",
                    obstaclesOf(world.collision(), report));
    // Something must still be under it: the object 1 cm lower touches furniture or an object.
    Eigen::Isometry3d lower = c.pose;
    lower.translation().z() -= 0.01;
    CollisionQuery under;
    under.ignore = {obj.body};
    under.otherAgents = false;
    under.self = false;
    if (!world.collision().checkShape(obj.shape, lower, under))
      return broken("placement of '" + obj.name + "'", "has nothing under it any more");
  }
  if (t.task == "see" && s.agents.size() == 1 && s.objects.size() == 1) {
    VisibilityResult seen = canSee(world, s.agents[0], s.objects[0]);
    if (!seen.visible) {
      Obstacle ob;
      ob.body = seen.blocker;
      std::vector<Obstacle> obstacles;
      if (!seen.blocker.empty()) obstacles.push_back(ob);
      return broken("see", "no longer holds (" + seen.reason + ")", obstacles);
    }
  }
  if (t.task == "reach" && s.agents.size() == 1 && s.objects.size() == 1) {
    TaskResult r = reachTask(world, s.agents[0], s.objects[0]);
    if (!r.ok) return broken("reach", "no longer holds (" + r.reason + ")");
  }
  return true;
}

bool meetsAny(const std::vector<Eigen::AlignedBox3d>& a, const Eigen::AlignedBox3d& b) {
  for (const auto& x : a)
    if (x.intersects(b)) return true;
  return false;
}

}  // namespace

void ChangedRegion::merge(const ChangedRegion& o) {
  boxes.insert(boxes.end(), o.boxes.begin(), o.boxes.end());
  freed.insert(freed.end(), o.freed.begin(), o.freed.end());
  for (int x : o.objects)
    if (!contains(objects, x)) objects.push_back(x);
  for (int x : o.agents)
    if (!contains(agents, x)) agents.push_back(x);
}

ChangedRegion ChangedRegion::fromOccupancy(const OccupancyChange& change) {
  ChangedRegion r;
  r.boxes = change.occupied;
  r.freed = change.freed;
  return r;
}

nlohmann::json ChangedRegion::toJson(const GeometricWorld& world) const {
  auto boxJson = [](const std::vector<Eigen::AlignedBox3d>& v) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& b : v)
      a.push_back({{"min", {b.min().x(), b.min().y(), b.min().z()}},
                   {"max", {b.max().x(), b.max().y(), b.max().z()}}});
    return a;
  };
  nlohmann::json j;
  j["boxes"] = boxJson(boxes);
  j["freed"] = boxJson(freed);
  j["objects"] = nlohmann::json::array();
  for (int o : objects) j["objects"].push_back(world.object(o).name);
  j["agents"] = nlohmann::json::array();
  for (int a : agents) j["agents"].push_back(world.agent(a).name);
  return j;
}

ChangedRegion changedSince(GeometricWorld& world, const GeometricSnapshot& before) {
  ChangedRegion r;
  const GeometricSnapshot now = world.snapshot();
  if (now.bases.size() != before.bases.size() ||
      now.objectPoses.size() != before.objectPoses.size())
    throw std::invalid_argument("changedSince: a snapshot of another world");
  for (size_t a = 0; a < now.bases.size(); ++a)
    if (!(now.bases[a] == before.bases[a]) || now.joints[a].size() != before.joints[a].size() ||
        now.joints[a] != before.joints[a])
      r.agents.push_back(int(a));
  for (size_t o = 0; o < now.objectPoses.size(); ++o)
    if (now.objectPoses[o].matrix() != before.objectPoses[o].matrix() ||
        !(now.holds[o] == before.holds[o]))
      r.objects.push_back(int(o));
  auto collect = [&](std::vector<Eigen::AlignedBox3d>& out) {
    for (int a : r.agents) out.push_back(agentBounds(world, a));
    for (int o : r.objects) out.push_back(objectBounds(world, o));
  };
  collect(r.boxes);
  {
    Restore back(world);
    world.restore(before);
    collect(r.boxes);
  }
  r.freed = r.boxes;
  return r;
}

bool SweptVolume::meets(const Eigen::AlignedBox3d& box) const {
  if (!bounds.intersects(box)) return false;
  return meetsAny(boxes, box);
}

bool SweptVolume::meets(const std::vector<Eigen::AlignedBox3d>& other) const {
  for (const auto& b : other)
    if (meets(b)) return true;
  return false;
}

void prepareStoredPlan(GeometricWorld& world, StoredPlan& plan, size_t from) {
  Restore restore(world);
  for (size_t k = from; k < plan.steps.size(); ++k) {
    StoredSolution& s = plan.steps[k];
    computeAnchors(world, s);
    computeVolume(world, s);
    applyChanges(world, s.task.changes);
  }
}

std::vector<Obstacle> obstaclesOf(const CollisionWorld& collision, const CollisionReport& report,
                                  int ignoreAgent) {
  std::map<BodyId, Obstacle> by;
  std::vector<BodyId> order;
  for (const Contact& c : report.contacts) {
    const BodyInfo& info = collision.info(c.b);
    if (ignoreAgent >= 0 && info.kind == BodyKind::AgentLink && info.owner == ignoreAgent) continue;
    auto [it, fresh] = by.try_emplace(c.b);
    Obstacle& o = it->second;
    if (fresh) {
      order.push_back(c.b);
      o.kind = info.kind;
      o.body = info.name;
      o.depth = -c.distance;
      o.point = c.point;
    } else if (-c.distance > o.depth) {
      o.depth = -c.distance;
      o.point = c.point;
    }
    if (c.voxel >= 0 && o.voxels.size() < 32) {
      auto [center, size] = collision.voxel(c.voxel);
      bool known = false;
      for (const auto& v : o.voxels) known = known || (v.center - center).norm() < 1e-6;
      if (!known) o.voxels.push_back({center, size});
    }
  }
  std::vector<Obstacle> out;
  for (BodyId b : order) out.push_back(std::move(by[b]));
  return out;
}

RecheckReport recheckPlan(GeometricWorld& world, const StoredPlan& plan,
                          const ChangedRegion& change, const RecheckOptions& o) {
  const auto t0 = Clock::now();
  RecheckReport report;
  Restore restore(world);
  for (size_t k = o.from; k < plan.steps.size(); ++k) {
    const StoredSolution& s = plan.steps[k];
    if (s.action < o.executed.size() && o.executed[s.action]) continue;
    bool named = false;
    for (int a : s.agents) named = named || contains(change.agents, a);
    for (int x : s.objects) named = named || contains(change.objects, x);
    if (o.all || named || s.volume.meets(change.boxes)) {
      report.checked.push_back(k);
      StepVerdict v;
      v.step = k;
      v.action = s.action;
      if (!checkStep(world, s, o, v)) {
        report.broken.push_back(std::move(v));
        if (o.stopAtFirst) break;
      }
    } else {
      ++report.skipped;
    }
    applyChanges(world, s.task.changes);
  }
  report.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return report;
}

nlohmann::json RecheckReport::toJson(const StoredPlan& plan) const {
  nlohmann::json j;
  j["ok"] = ok();
  j["checked"] = checked;
  j["skipped"] = skipped;
  j["ms"] = std::round(seconds * 1e6) / 1e3;
  nlohmann::json b = nlohmann::json::array();
  for (const StepVerdict& v : broken) {
    nlohmann::json x;
    x["step"] = v.step;
    x["action"] = v.action;
    x["label"] = v.step < plan.steps.size() ? plan.steps[v.step].label : "";
    x["part"] = v.part;
    x["reason"] = v.reason;
    nlohmann::json obs = nlohmann::json::array();
    for (const Obstacle& ob : v.obstacles) {
      nlohmann::json oj;
      oj["body"] = ob.body;
      oj["point"] = {ob.point.x(), ob.point.y(), ob.point.z()};
      oj["depth"] = ob.depth;
      if (!ob.voxels.empty()) {
        oj["voxels"] = nlohmann::json::array();
        for (const auto& vx : ob.voxels)
          oj["voxels"].push_back(
              {{"center", {vx.center.x(), vx.center.y(), vx.center.z()}}, {"size", vx.size}});
      }
      obs.push_back(oj);
    }
    x["obstacles"] = obs;
    b.push_back(x);
  }
  j["broken"] = b;
  return j;
}

}  // namespace hatp::gtp
