#include "hatp/gtp/world.hpp"

#include <algorithm>
#include <cstring>
#include <map>
#include <sstream>
#include <stdexcept>

namespace hatp::gtp {

namespace {
std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

void fnv(uint64_t& h, const void* data, size_t n) {
  auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
}
void fnv(uint64_t& h, double v) {
  if (v == 0) v = 0;  // -0 == 0
  fnv(h, &v, sizeof v);
}
}  // namespace

int Agent::effectorIndex(std::string_view n) const {
  for (size_t i = 0; i < effectors.size(); ++i)
    if (effectors[i].name == n) return int(i);
  return -1;
}

bool GeometricSnapshot::operator==(const GeometricSnapshot& o) const {
  if (bases != o.bases || holds != o.holds || joints.size() != o.joints.size() ||
      objectPoses.size() != o.objectPoses.size())
    return false;
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].size() != o.joints[i].size() || joints[i] != o.joints[i]) return false;
  for (size_t i = 0; i < objectPoses.size(); ++i)
    if (objectPoses[i].matrix() != o.objectPoses[i].matrix()) return false;
  return true;
}

uint64_t GeometricSnapshot::hash() const {
  uint64_t h = 14695981039346656037ull;
  for (const auto& b : bases) {
    fnv(h, b.x);
    fnv(h, b.y);
    fnv(h, b.theta);
  }
  for (const auto& q : joints)
    for (Eigen::Index i = 0; i < q.size(); ++i) fnv(h, q[i]);
  for (const auto& p : objectPoses)
    for (int i = 0; i < 12; ++i) fnv(h, p.matrix().data()[i]);
  for (const auto& hold : holds) {
    int a = hold ? hold->agent : -1, l = hold ? hold->link : -1;
    fnv(h, &a, sizeof a);
    fnv(h, &l, sizeof l);
    if (hold)
      for (int i = 0; i < 12; ++i) fnv(h, hold->linkToObject.matrix().data()[i]);
  }
  return h;
}

GeometricWorld::GeometricWorld(const SceneDesc& scene) : GeometricWorld(scene, Options{}) {}

GeometricWorld::GeometricWorld(const SceneDesc& scene, Options options)
    : name_(scene.name), collision_(std::make_unique<CollisionWorld>(options.collision)) {
  // Occupancy first: its body is the collision world's first.
  if (!scene.occupancy.file.empty()) {
    try {
      occupancy_ = std::shared_ptr<OccupancyMap>(OccupancyMap::load(scene.occupancy.file));
    } catch (const std::exception& e) {
      throw SceneError("/occupancy/file", e.what());
    }
  } else {
    occupancy_ = std::make_shared<OccupancyMap>(scene.occupancy.resolution);
  }
  for (size_t i = 0; i < scene.occupancy.boxes.size(); ++i) {
    try {
      occupancy_->setBox(scene.occupancy.boxes[i], true);
    } catch (const std::exception& e) {
      throw SceneError("/occupancy/boxes/" + std::to_string(i), e.what());
    }
  }
  for (const auto& p : scene.occupancy.points) occupancy_->setVoxel(p, true);
  collision_->setOccupancy(occupancy_);

  // Objects and furniture.
  auto addObject = [&](const BodyDesc& d, bool movable) {
    Object o;
    o.name = d.name;
    o.movable = movable;
    o.shape = d.shape;
    o.pose = d.pose;
    int index = int(objects_.size());
    o.body = collision_->addBody(
        d.shape, d.pose, {movable ? BodyKind::Object : BodyKind::Furniture, index, -1, d.name});
    objects_.push_back(std::move(o));
  };
  for (const auto& d : scene.furniture) addObject(d, false);
  for (const auto& d : scene.objects) addObject(d, true);

  // Agents.
  std::map<std::string, std::shared_ptr<const RobotModel>> models;  // by URDF text
  for (const AgentDesc& d : scene.agents) {
    const std::string urdfPath = d.jsonPath + (d.urdfSource == "<inline>" ? "/urdf_text" : "/urdf");
    auto& model = models[d.urdfText];
    if (!model) {
      try {
        model = std::make_shared<const RobotModel>(RobotModel::fromUrdf(d.urdfText, d.urdfSource));
      } catch (const ModelError& e) {
        throw SceneError(urdfPath, e.what());
      }
    }
    Agent a;
    a.name = d.name;
    a.kind = d.kind;
    a.model = model;
    a.base = d.base;
    a.base.theta = wrapAngle(a.base.theta);
    auto jointVector = [&](const std::map<std::string, double>& values, const std::string& path,
                           Eigen::VectorXd q) {
      for (const auto& [joint, value] : values) {
        int j = model->jointIndex(joint);
        if (j < 0)
          throw SceneError(path + "/" + joint,
                           "model '" + model->name() + "' has no joint '" + joint + "'");
        int v = model->joints()[size_t(j)].variable;
        if (v < 0) throw SceneError(path + "/" + joint, "joint '" + joint + "' is fixed");
        if (!model->isContinuous(v) &&
            (value < model->lowerLimits()[v] - 1e-9 || value > model->upperLimits()[v] + 1e-9))
          throw SceneError(path + "/" + joint, "value " + num(value) + " outside the limits [" +
                                                   num(model->lowerLimits()[v]) + ", " +
                                                   num(model->upperLimits()[v]) + "]");
        q[v] = value;
      }
      return model->clamp(q);
    };
    a.joints = jointVector(d.joints, d.jsonPath + "/joints", model->neutral());
    a.navigationPosture =
        jointVector(d.navigationJoints, d.jsonPath + "/navigation_joints", a.joints);
    for (size_t i = 0; i < d.endEffectors.size(); ++i) {
      const auto& e = d.endEffectors[i];
      std::string path = d.jsonPath + "/end_effectors/" + std::to_string(i);
      if (model->linkIndex(e.link) < 0)
        throw SceneError(path + "/link",
                         "model '" + model->name() + "' has no link '" + e.link + "'");
      if (!e.baseLink.empty() && model->linkIndex(e.baseLink) < 0)
        throw SceneError(path + "/base_link",
                         "model '" + model->name() + "' has no link '" + e.baseLink + "'");
      try {
        a.effectors.push_back({e.name, model->chain(e.baseLink, e.link, e.tool), e.maxOpening});
      } catch (const ModelError& err) {
        throw SceneError(path, err.what());
      }
    }
    if (d.eye) {
      int l = model->linkIndex(d.eye->link);
      if (l < 0)
        throw SceneError(d.jsonPath + "/eye/link",
                         "model '" + model->name() + "' has no link '" + d.eye->link + "'");
      a.eye = Eye{l, d.eye->offset};
    }
    // Collision bodies, one per collision element.
    int index = int(agents_.size());
    const auto& links = model->links();
    for (size_t l = 0; l < links.size(); ++l)
      for (const auto& c : links[l].collisions) {
        LinkBody lb;
        lb.link = int(l);
        lb.origin = c.origin;
        lb.body = collision_->addBody(
            c.shape, Eigen::Isometry3d::Identity(),
            {BodyKind::AgentLink, index, int(l), d.name + "/" + links[l].name}, d.padding);
        a.bodies.push_back(lb);
      }
    // Self-collision: the same link, adjacent links and the scene's pairs are ignored.
    std::vector<std::pair<int, int>> allowedLinks = model->adjacentLinkPairs();
    for (size_t i = 0; i < d.disabledCollisions.size(); ++i) {
      const auto& [x, y] = d.disabledCollisions[i];
      std::string path = d.jsonPath + "/disable_collisions/" + std::to_string(i);
      int lx = model->linkIndex(x), ly = model->linkIndex(y);
      if (lx < 0)
        throw SceneError(path + "/0", "model '" + model->name() + "' has no link '" + x + "'");
      if (ly < 0)
        throw SceneError(path + "/1", "model '" + model->name() + "' has no link '" + y + "'");
      allowedLinks.emplace_back(lx, ly);
    }
    for (size_t i = 0; i < a.bodies.size(); ++i)
      for (size_t j = i + 1; j < a.bodies.size(); ++j) {
        int li = a.bodies[i].link, lj = a.bodies[j].link;
        bool allowed = li == lj;
        for (const auto& [x, y] : allowedLinks)
          allowed = allowed || (x == li && y == lj) || (x == lj && y == li);
        if (allowed) collision_->allowCollision(a.bodies[i].body, a.bodies[j].body);
      }
    agents_.push_back(std::move(a));
    updateAgentBodies(index);
  }

  for (const auto& l : scene.locations) {
    Location loc;
    loc.name = l.name;
    loc.pose = l.pose;
    if (!l.pose) loc.region = Eigen::AlignedBox2d(l.regionMin, l.regionMax);
    loc.theta = l.theta;
    locations_.push_back(loc);
  }
  for (const auto& s : scene.supports) {
    Support sp;
    sp.name = s.name;
    sp.furniture = objectIndex(s.furniture);
    const Object& f = objects_[size_t(sp.furniture)];
    Eigen::Vector2d half = f.shape.size.head<2>() / 2;
    sp.z = f.shape.size.z() / 2;
    if (s.regionMin) {
      sp.min = *s.regionMin;
      sp.max = *s.regionMax;
      for (int k = 0; k < 2; ++k)
        if (sp.min[k] < -half[k] - 1e-9 || sp.max[k] > half[k] + 1e-9)
          throw SceneError(s.jsonPath + "/region",
                           "the region goes beyond the top of '" + f.name + "'");
    } else {
      sp.min = -half + Eigen::Vector2d::Constant(s.margin);
      sp.max = half - Eigen::Vector2d::Constant(s.margin);
      if (!(sp.min.array() < sp.max.array()).all())
        throw SceneError(s.jsonPath + "/margin", "the margin leaves nothing of '" + f.name + "'");
    }
    supports_.push_back(sp);
  }

  if (scene.bounds) {
    bounds_ = *scene.bounds;
  } else {
    Eigen::AlignedBox2d b;
    for (const auto& o : objects_) {
      Eigen::Vector3d h = o.shape.halfExtents();
      for (int c = 0; c < 8; ++c) {
        Eigen::Vector3d corner((c & 1) ? h.x() : -h.x(), (c & 2) ? h.y() : -h.y(),
                               (c & 4) ? h.z() : -h.z());
        b.extend((o.pose * corner).head<2>());
      }
    }
    for (const auto& a : agents_) b.extend(Eigen::Vector2d(a.base.x, a.base.y));
    for (const auto& l : locations_) {
      if (l.pose) {
        b.extend(Eigen::Vector2d(l.pose->x, l.pose->y));
      } else {
        b.extend(l.region);
      }
    }
    if (b.isEmpty()) b = Eigen::AlignedBox2d(Eigen::Vector2d(0, 0), Eigen::Vector2d(0, 0));
    b.min() -= Eigen::Vector2d::Constant(1.0);
    b.max() += Eigen::Vector2d::Constant(1.0);
    bounds_ = b;
  }
}

GeometricWorld::~GeometricWorld() = default;

Eigen::AlignedBox3d GeometricWorld::occupancyLimits() const {
  return Eigen::AlignedBox3d(Eigen::Vector3d(bounds_.min().x() - 2, bounds_.min().y() - 2, -1),
                             Eigen::Vector3d(bounds_.max().x() + 2, bounds_.max().y() + 2, 10));
}

template <typename T>
static int findByName(const std::vector<T>& v, std::string_view name) {
  for (size_t i = 0; i < v.size(); ++i)
    if (v[i].name == name) return int(i);
  return -1;
}

int GeometricWorld::agentIndex(std::string_view n) const {
  return findByName(agents_, n);
}
int GeometricWorld::objectIndex(std::string_view n) const {
  return findByName(objects_, n);
}
int GeometricWorld::locationIndex(std::string_view n) const {
  return findByName(locations_, n);
}
int GeometricWorld::supportIndex(std::string_view n) const {
  return findByName(supports_, n);
}

int GeometricWorld::requireAgent(std::string_view n) const {
  int i = agentIndex(n);
  if (i < 0) throw std::invalid_argument("unknown agent '" + std::string(n) + "'");
  return i;
}
int GeometricWorld::requireObject(std::string_view n) const {
  int i = objectIndex(n);
  if (i < 0) throw std::invalid_argument("unknown object '" + std::string(n) + "'");
  return i;
}
int GeometricWorld::requireLocation(std::string_view n) const {
  int i = locationIndex(n);
  if (i < 0) throw std::invalid_argument("unknown location '" + std::string(n) + "'");
  return i;
}

void GeometricWorld::setBase(int agent, const Pose2& base) {
  Agent& a = agents_.at(size_t(agent));
  a.base = base;
  a.base.theta = wrapAngle(base.theta);
  updateAgentBodies(agent);
}

void GeometricWorld::setJoints(int agent, const Eigen::VectorXd& q) {
  Agent& a = agents_.at(size_t(agent));
  if (q.size() != Eigen::Index(a.model->variableCount()))
    throw std::invalid_argument("agent '" + a.name + "' has " +
                                std::to_string(a.model->variableCount()) + " joints, not " +
                                std::to_string(q.size()));
  a.joints = a.model->clamp(q);
  updateAgentBodies(agent);
}

void GeometricWorld::setJoint(int agent, const std::string& joint, double value) {
  Agent& a = agents_.at(size_t(agent));
  int v = a.model->variableIndex(joint);
  if (v < 0)
    throw std::invalid_argument("agent '" + a.name + "' has no movable joint '" + joint + "'");
  Eigen::VectorXd q = a.joints;
  q[v] = value;
  setJoints(agent, q);
}

void GeometricWorld::setObjectPose(int object, const Eigen::Isometry3d& pose) {
  Object& o = objects_.at(size_t(object));
  if (o.heldBy) {
    // Held: the pose moves the grasp.
    o.heldBy->linkToObject = linkPose(o.heldBy->agent, o.heldBy->link).inverse() * pose;
  }
  o.pose = pose;
  updateObjectBody(object);
}

bool GeometricWorld::nearHoldLink(int agent, int holdLink, int l) const {
  const auto& links = agents_.at(size_t(agent)).model->links();
  if (l == holdLink || l == links[size_t(holdLink)].parentLink) return true;
  for (int p = l; p >= 0; p = links[size_t(p)].parentLink)
    if (p == holdLink) return true;
  return false;
}

void GeometricWorld::setHoldCollisions(int object, bool allowed) {
  const Object& o = objects_[size_t(object)];
  const Agent& a = agents_[size_t(o.heldBy->agent)];
  for (const auto& b : a.bodies)
    if (nearHoldLink(o.heldBy->agent, o.heldBy->link, b.link))
      collision_->allowCollision(o.body, b.body, allowed);
}

void GeometricWorld::attach(int object, int agent, int link) {
  Object& o = objects_.at(size_t(object));
  if (o.heldBy) detach(object);
  const Agent& a = agents_.at(size_t(agent));
  if (link < 0 || size_t(link) >= a.model->links().size())
    throw std::invalid_argument("agent '" + a.name + "' has no link " + std::to_string(link));
  o.heldBy = Hold{agent, link, linkPose(agent, link).inverse() * o.pose};
  setHoldCollisions(object, true);
}

void GeometricWorld::attach(int object, int agent, int link,
                            const Eigen::Isometry3d& linkToObject) {
  Object& o = objects_.at(size_t(object));
  if (o.heldBy) detach(object);
  const Agent& a = agents_.at(size_t(agent));
  if (link < 0 || size_t(link) >= a.model->links().size())
    throw std::invalid_argument("agent '" + a.name + "' has no link " + std::to_string(link));
  o.heldBy = Hold{agent, link, linkToObject};
  o.pose = linkPose(agent, link) * linkToObject;
  setHoldCollisions(object, true);
  updateObjectBody(object);
}

void GeometricWorld::detach(int object) {
  Object& o = objects_.at(size_t(object));
  if (!o.heldBy) return;
  setHoldCollisions(object, false);
  o.heldBy.reset();
}

Eigen::Isometry3d GeometricWorld::basePose(int agent) const {
  return agents_.at(size_t(agent)).base.toIsometry();
}

Eigen::Isometry3d GeometricWorld::linkPose(int agent, int link) const {
  const Agent& a = agents_.at(size_t(agent));
  return a.base.toIsometry() * a.model->linkPose(a.joints, link);
}

Eigen::Isometry3d GeometricWorld::effectorPose(int agent, int effector) const {
  const Agent& a = agents_.at(size_t(agent));
  const KinematicChain& c = a.effectors.at(size_t(effector)).chain;
  return chainBasePose(agent, effector) * c.forward(c.extract(a.joints));
}

Eigen::Isometry3d GeometricWorld::chainBasePose(int agent, int effector) const {
  const Agent& a = agents_.at(size_t(agent));
  return linkPose(agent, a.effectors.at(size_t(effector)).chain.baseLink());
}

Eigen::Vector3d GeometricWorld::eyePosition(int agent) const {
  const Agent& a = agents_.at(size_t(agent));
  if (!a.eye) throw std::invalid_argument("agent '" + a.name + "' has no eye in the scene");
  return linkPose(agent, a.eye->link) * a.eye->offset;
}

void GeometricWorld::linkPoses(int agent, const Pose2& base, const Eigen::VectorXd& q,
                               std::vector<Eigen::Isometry3d>& out) const {
  const Agent& a = agents_.at(size_t(agent));
  a.model->linkPoses(q, out);
  const Eigen::Isometry3d b = base.toIsometry();
  for (auto& t : out) t = b * t;
}

void GeometricWorld::bodyPoses(int agent, const Pose2& base, const Eigen::VectorXd& q,
                               std::vector<Eigen::Isometry3d>& out) const {
  const Agent& a = agents_.at(size_t(agent));
  linkPoses(agent, base, q, scratch_);
  out.resize(a.bodies.size());
  for (size_t i = 0; i < a.bodies.size(); ++i)
    out[i] = scratch_[size_t(a.bodies[i].link)] * a.bodies[i].origin;
}

std::vector<BodyId> GeometricWorld::agentBodies(int agent) const {
  std::vector<BodyId> out;
  for (const auto& b : agents_.at(size_t(agent)).bodies) out.push_back(b.body);
  return out;
}

void GeometricWorld::updateAgentBodies(int agent) {
  const Agent& a = agents_[size_t(agent)];
  std::vector<Eigen::Isometry3d> poses;
  bodyPoses(agent, a.base, a.joints, poses);
  for (size_t i = 0; i < a.bodies.size(); ++i) collision_->setPose(a.bodies[i].body, poses[i]);
  updateHeldObjects(agent);
}

void GeometricWorld::updateHeldObjects(int agent) {
  for (size_t i = 0; i < objects_.size(); ++i) {
    Object& o = objects_[i];
    if (!o.heldBy || o.heldBy->agent != agent) continue;
    o.pose = linkPose(agent, o.heldBy->link) * o.heldBy->linkToObject;
    updateObjectBody(int(i));
  }
}

void GeometricWorld::updateObjectBody(int object) {
  const Object& o = objects_[size_t(object)];
  collision_->setPose(o.body, o.pose);
}

bool GeometricWorld::agentInCollision(int agent, CollisionReport* report,
                                      const CollisionQuery& query) {
  std::vector<BodyId> bodies = agentBodies(agent);
  return collision_->check(bodies, query, report);
}

bool GeometricWorld::objectInCollision(int object, CollisionReport* report,
                                       const CollisionQuery& query) {
  return collision_->check(objects_.at(size_t(object)).body, query, report);
}

void GeometricWorld::setOccupancy(std::shared_ptr<OccupancyMap> map) {
  if (!map) map = std::make_shared<OccupancyMap>(occupancy_->resolution());
  occupancy_ = std::move(map);
  collision_->setOccupancy(occupancy_);
}

GeometricSnapshot GeometricWorld::snapshot() const {
  GeometricSnapshot s;
  for (const auto& a : agents_) {
    s.bases.push_back(a.base);
    s.joints.push_back(a.joints);
  }
  for (const auto& o : objects_) {
    s.objectPoses.push_back(o.pose);
    s.holds.push_back(o.heldBy);
  }
  return s;
}

void GeometricWorld::restore(const GeometricSnapshot& s) {
  if (s.bases.size() != agents_.size() || s.joints.size() != agents_.size() ||
      s.objectPoses.size() != objects_.size() || s.holds.size() != objects_.size())
    throw std::invalid_argument("snapshot of another world");
  for (size_t i = 0; i < objects_.size(); ++i) {
    Object& o = objects_[i];
    if (o.heldBy && !(s.holds[i] && *s.holds[i] == *o.heldBy)) detach(int(i));
  }
  for (size_t i = 0; i < agents_.size(); ++i) {
    Agent& a = agents_[i];
    if (s.joints[i].size() != a.joints.size())
      throw std::invalid_argument("snapshot of another world");
    a.base = s.bases[i];
    a.joints = s.joints[i];
  }
  for (size_t i = 0; i < objects_.size(); ++i) {
    Object& o = objects_[i];
    o.pose = s.objectPoses[i];
    if (s.holds[i] && !o.heldBy) {
      o.heldBy = s.holds[i];
      setHoldCollisions(int(i), true);
    }
    o.heldBy = s.holds[i];
  }
  // Bodies from the saved values (held objects keep their saved pose, which is consistent).
  for (size_t i = 0; i < agents_.size(); ++i) {
    const Agent& a = agents_[i];
    std::vector<Eigen::Isometry3d> poses;
    bodyPoses(int(i), a.base, a.joints, poses);
    for (size_t k = 0; k < a.bodies.size(); ++k) collision_->setPose(a.bodies[k].body, poses[k]);
  }
  for (size_t i = 0; i < objects_.size(); ++i) updateObjectBody(int(i));
}

uint64_t SnapshotTrail::push(const GeometricWorld& world) {
  snapshots_.push_back(world.snapshot());
  return snapshots_.size() - 1;
}

void SnapshotTrail::undo(GeometricWorld& world, uint64_t token) {
  if (token >= snapshots_.size()) throw std::out_of_range("snapshot trail: unknown token");
  world.restore(snapshots_[token]);
  snapshots_.resize(token);
}

}  // namespace hatp::gtp
