#include "hatp/gtp/collision.hpp"

#include <btBulletCollisionCommon.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <stdexcept>
#include <unordered_set>

#include "hatp/gtp/occupancy.hpp"

namespace hatp::gtp {

namespace {

btTransform toBt(const Eigen::Isometry3d& t) {
  const Eigen::Matrix3d& r = t.linear();
  btMatrix3x3 m(btScalar(r(0, 0)), btScalar(r(0, 1)), btScalar(r(0, 2)), btScalar(r(1, 0)),
                btScalar(r(1, 1)), btScalar(r(1, 2)), btScalar(r(2, 0)), btScalar(r(2, 1)),
                btScalar(r(2, 2)));
  const Eigen::Vector3d& p = t.translation();
  return btTransform(m, btVector3(btScalar(p.x()), btScalar(p.y()), btScalar(p.z())));
}

Eigen::Isometry3d fromBt(const btTransform& t) {
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  const btMatrix3x3& m = t.getBasis();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out.linear()(i, j) = m[i][j];
  out.translation() = Eigen::Vector3d(t.getOrigin().x(), t.getOrigin().y(), t.getOrigin().z());
  return out;
}

btVector3 toBt(const Eigen::Vector3d& v) {
  return btVector3(btScalar(v.x()), btScalar(v.y()), btScalar(v.z()));
}

uint64_t pairKey(BodyId a, BodyId b) {
  if (a > b) std::swap(a, b);
  return (uint64_t(uint32_t(a)) << 32) | uint32_t(b);
}

std::unique_ptr<btCollisionShape> makeShape(const Shape& s, double padding, double margin) {
  std::unique_ptr<btCollisionShape> shape;
  switch (s.type) {
    case Shape::Type::Box:
      shape = std::make_unique<btBoxShape>(toBt(s.size / 2 + Eigen::Vector3d::Constant(padding)));
      shape->setMargin(btScalar(margin));
      break;
    case Shape::Type::Cylinder:
      shape = std::make_unique<btCylinderShapeZ>(btVector3(btScalar(s.radius + padding),
                                                           btScalar(s.radius + padding),
                                                           btScalar(s.length / 2 + padding)));
      shape->setMargin(btScalar(margin));
      break;
    case Shape::Type::Sphere:
      // A sphere's margin is its radius: leave it.
      shape = std::make_unique<btSphereShape>(btScalar(s.radius + padding));
      break;
  }
  return shape;
}

constexpr BodyId kProbe = -2;

}  // namespace

struct CollisionWorld::Impl {
  struct Body {
    std::unique_ptr<btCollisionShape> shape;
    std::unique_ptr<btCollisionObject> object;
    BodyInfo info;
    bool enabled = true;
    bool inWorld = false;
  };

  Options options;
  btDefaultCollisionConfiguration config;
  btCollisionDispatcher dispatcher{&config};
  btDbvtBroadphase broadphase;
  std::vector<Body> bodies;  // declared before the world: the world goes first
  std::unordered_set<uint64_t> allowed;

  std::shared_ptr<const OccupancyMap> map;
  uint64_t mapVersion = 0;
  BodyId occupancyBody = -1;
  std::map<double, std::unique_ptr<btBoxShape>> voxelShapes;  // one box per voxel size
  size_t occupancyBoxes = 0;
  double rebuildSeconds = 0;

  btCollisionWorld world{&dispatcher, &broadphase, &config};

  explicit Impl(Options o) : options(o) {}

  ~Impl() {
    for (auto& b : bodies)
      if (b.inWorld) world.removeCollisionObject(b.object.get());
  }

  Body& body(BodyId id) {
    if (id < 0 || size_t(id) >= bodies.size())
      throw std::out_of_range("collision world: no body " + std::to_string(id));
    return bodies[size_t(id)];
  }

  void place(Body& b, bool in) {
    if (in == b.inWorld) return;
    if (in)
      world.addCollisionObject(b.object.get(), btBroadphaseProxy::DefaultFilter,
                               btBroadphaseProxy::AllFilter);
    else
      world.removeCollisionObject(b.object.get());
    b.inWorld = in;
  }

  // Whether the query wants contacts between `self` (a body, or kProbe with selfInfo null)
  // and `other`.
  bool selected(BodyId self, const BodyInfo* selfInfo, BodyId other,
                const CollisionQuery& q) const {
    if (other < 0 || other == self || size_t(other) >= bodies.size()) return false;
    const Body& o = bodies[size_t(other)];
    if (!o.enabled) return false;
    if (self >= 0 && allowed.count(pairKey(self, other))) return false;
    if (!q.ignore.empty() && std::find(q.ignore.begin(), q.ignore.end(), other) != q.ignore.end())
      return false;
    switch (o.info.kind) {
      case BodyKind::Furniture:
        return q.furniture;
      case BodyKind::Object:
        return q.objects;
      case BodyKind::Occupancy:
        return q.occupancy;
      case BodyKind::AgentLink:
        if (o.info.owner == q.ignoreAgent) return false;
        if (selfInfo && selfInfo->kind == BodyKind::AgentLink && selfInfo->owner == o.info.owner)
          return q.self;
        return q.otherAgents;
    }
    return false;
  }

  struct ContactCallback : btCollisionWorld::ContactResultCallback {
    const Impl* impl;
    const CollisionQuery* query;
    BodyId self;
    const BodyInfo* selfInfo;
    CollisionReport* report;
    double tolerance;
    bool found = false;

    bool needsCollision(btBroadphaseProxy* proxy) const override {
      if (found && !query->allContacts) return false;
      auto* obj = static_cast<const btCollisionObject*>(proxy->m_clientObject);
      return impl->selected(self, selfInfo, obj->getUserIndex(), *query);
    }

    btScalar addSingleResult(btManifoldPoint& cp, const btCollisionObjectWrapper* w0, int,
                             int index0, const btCollisionObjectWrapper* w1, int,
                             int index1) override {
      if (cp.getDistance() >= -tolerance) return 0;
      if (found && !query->allContacts) return 0;
      found = true;
      if (report) {
        BodyId id0 = w0->getCollisionObject()->getUserIndex();
        BodyId id1 = w1->getCollisionObject()->getUserIndex();
        BodyId other = id0 == self ? id1 : id0;
        // The occupancy compound's child: which voxel (one contact per voxel).
        const int voxel = other == impl->occupancyBody ? (id0 == self ? index1 : index0) : -1;
        btVector3 p = cp.getPositionWorldOnB();
        // Several manifold points per pair: keep the deepest only.
        for (auto& c : report->contacts) {
          if (c.a == self && c.b == other && c.voxel == voxel) {
            if (cp.getDistance() < c.distance) {
              c.distance = cp.getDistance();
              c.point = Eigen::Vector3d(p.x(), p.y(), p.z());
            }
            return 0;
          }
        }
        report->contacts.push_back(
            {self, other, cp.getDistance(), Eigen::Vector3d(p.x(), p.y(), p.z()), voxel});
      }
      return 0;
    }
  };

  void rebuildOccupancy() {
    auto start = std::chrono::steady_clock::now();
    std::vector<OccupancyMap::Voxel> voxels;
    if (map) voxels = map->occupiedVoxels();
    Body& b = bodies[size_t(occupancyBody)];
    place(b, false);
    auto compound = std::make_unique<btCompoundShape>(true, int(voxels.size()));
    std::map<double, std::unique_ptr<btBoxShape>> shapes;
    for (const auto& v : voxels) {
      auto& s = shapes[v.size];
      if (!s) {
        s = std::make_unique<btBoxShape>(
            btVector3(btScalar(v.size / 2), btScalar(v.size / 2), btScalar(v.size / 2)));
        s->setMargin(btScalar(options.margin));
      }
      btTransform t;
      t.setIdentity();
      t.setOrigin(toBt(v.center));
      compound->addChildShape(t, s.get());
    }
    b.object->setCollisionShape(compound.get());
    b.shape = std::move(compound);  // the old compound goes, then its boxes
    voxelShapes = std::move(shapes);
    occupancyBoxes = voxels.size();
    if (!voxels.empty() && b.enabled) place(b, true);
    mapVersion = map ? map->version() : 0;
    rebuildSeconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
};

CollisionWorld::CollisionWorld() : CollisionWorld(Options{}) {}

CollisionWorld::CollisionWorld(Options options) : impl_(std::make_unique<Impl>(options)) {
  // The occupancy body exists from the start (empty, out of the world until the map has voxels).
  Impl::Body b;
  b.shape = std::make_unique<btCompoundShape>();
  b.object = std::make_unique<btCollisionObject>();
  b.object->setCollisionShape(b.shape.get());
  b.object->setUserIndex(0);
  b.info = {BodyKind::Occupancy, -1, -1, "occupancy map"};
  impl_->bodies.push_back(std::move(b));
  impl_->occupancyBody = 0;
}

CollisionWorld::~CollisionWorld() = default;

BodyId CollisionWorld::addBody(const Shape& shape, const Eigen::Isometry3d& pose, BodyInfo info,
                               double padding) {
  Impl::Body b;
  b.shape = makeShape(shape, padding, impl_->options.margin);
  b.object = std::make_unique<btCollisionObject>();
  b.object->setCollisionShape(b.shape.get());
  b.object->setWorldTransform(toBt(pose));
  BodyId id = BodyId(impl_->bodies.size());
  b.object->setUserIndex(id);
  b.info = std::move(info);
  impl_->bodies.push_back(std::move(b));
  impl_->place(impl_->bodies.back(), true);
  return id;
}

void CollisionWorld::setPose(BodyId body, const Eigen::Isometry3d& pose, bool updateBroadphase) {
  Impl::Body& b = impl_->body(body);
  b.object->setWorldTransform(toBt(pose));
  if (updateBroadphase && b.inWorld) impl_->world.updateSingleAabb(b.object.get());
}

Eigen::Isometry3d CollisionWorld::pose(BodyId body) const {
  return fromBt(impl_->body(body).object->getWorldTransform());
}

void CollisionWorld::refreshBroadphase(BodyId body) {
  Impl::Body& b = impl_->body(body);
  if (b.inWorld) impl_->world.updateSingleAabb(b.object.get());
}

void CollisionWorld::setEnabled(BodyId body, bool enabled) {
  Impl::Body& b = impl_->body(body);
  b.enabled = enabled;
  bool in = enabled && (body != impl_->occupancyBody || impl_->occupancyBoxes > 0);
  impl_->place(b, in);
  if (in) impl_->world.updateSingleAabb(b.object.get());
}

bool CollisionWorld::enabled(BodyId body) const {
  return impl_->body(body).enabled;
}
const BodyInfo& CollisionWorld::info(BodyId body) const {
  return impl_->body(body).info;
}
size_t CollisionWorld::bodyCount() const {
  return impl_->bodies.size();
}
const CollisionWorld::Options& CollisionWorld::options() const {
  return impl_->options;
}

void CollisionWorld::allowCollision(BodyId a, BodyId b, bool allowed) {
  if (allowed)
    impl_->allowed.insert(pairKey(a, b));
  else
    impl_->allowed.erase(pairKey(a, b));
}

bool CollisionWorld::collisionAllowed(BodyId a, BodyId b) const {
  return impl_->allowed.count(pairKey(a, b)) > 0;
}

void CollisionWorld::setOccupancy(std::shared_ptr<const OccupancyMap> map) {
  impl_->map = std::move(map);
  impl_->rebuildOccupancy();
}

void CollisionWorld::syncOccupancy() {
  uint64_t v = impl_->map ? impl_->map->version() : 0;
  if (v != impl_->mapVersion) impl_->rebuildOccupancy();
}

BodyId CollisionWorld::occupancyBody() const {
  return impl_->occupancyBoxes > 0 ? impl_->occupancyBody : -1;
}
size_t CollisionWorld::occupancyBoxCount() const {
  return impl_->occupancyBoxes;
}
std::pair<Eigen::Vector3d, double> CollisionWorld::voxel(int index) const {
  const auto* compound =
      static_cast<const btCompoundShape*>(impl_->bodies[size_t(impl_->occupancyBody)].shape.get());
  if (index < 0 || index >= compound->getNumChildShapes())
    throw std::out_of_range("collision world: no voxel " + std::to_string(index));
  const btVector3& c = compound->getChildTransform(index).getOrigin();
  const auto* box = static_cast<const btBoxShape*>(compound->getChildShape(index));
  return {Eigen::Vector3d(c.x(), c.y(), c.z()), 2 * double(box->getHalfExtentsWithoutMargin().x())};
}

Eigen::AlignedBox3d CollisionWorld::bounds(BodyId body) const {
  const Impl::Body& b = impl_->bodies.at(size_t(body));
  btVector3 lo, hi;
  b.shape->getAabb(b.object->getWorldTransform(), lo, hi);
  return Eigen::AlignedBox3d(Eigen::Vector3d(lo.x(), lo.y(), lo.z()),
                             Eigen::Vector3d(hi.x(), hi.y(), hi.z()));
}

double CollisionWorld::lastOccupancyRebuildSeconds() const {
  return impl_->rebuildSeconds;
}

bool CollisionWorld::check(std::span<const BodyId> bodies, const CollisionQuery& query,
                           CollisionReport* report) {
  syncOccupancy();
  bool any = false;
  for (BodyId id : bodies) {
    Impl::Body& b = impl_->body(id);
    if (!b.enabled) continue;
    Impl::ContactCallback cb;
    cb.impl = impl_.get();
    cb.query = &query;
    cb.self = id;
    cb.selfInfo = &b.info;
    cb.report = report;
    cb.tolerance = impl_->options.penetrationTolerance;
    impl_->world.contactTest(b.object.get(), cb);
    any = any || cb.found;
    if (any && !query.allContacts) return true;
  }
  return any;
}

bool CollisionWorld::checkShape(const Shape& shape, const Eigen::Isometry3d& pose,
                                const CollisionQuery& query, CollisionReport* report) {
  syncOccupancy();
  auto s = makeShape(shape, 0, impl_->options.margin);
  btCollisionObject probe;
  probe.setCollisionShape(s.get());
  probe.setWorldTransform(toBt(pose));
  probe.setUserIndex(kProbe);
  Impl::ContactCallback cb;
  cb.impl = impl_.get();
  cb.query = &query;
  cb.self = kProbe;
  cb.selfInfo = nullptr;
  cb.report = report;
  cb.tolerance = impl_->options.penetrationTolerance;
  impl_->world.contactTest(&probe, cb);
  return cb.found;
}

CollisionWorld::RayHit CollisionWorld::rayCast(const Eigen::Vector3d& from,
                                               const Eigen::Vector3d& to,
                                               const std::function<bool(BodyId)>& skip,
                                               bool withOccupancy) {
  if (withOccupancy) syncOccupancy();
  struct Callback : btCollisionWorld::ClosestRayResultCallback {
    using ClosestRayResultCallback::ClosestRayResultCallback;
    const Impl* impl = nullptr;
    const std::function<bool(BodyId)>* skip = nullptr;
    bool withOccupancy = false;
    bool needsCollision(btBroadphaseProxy* proxy) const override {
      auto* obj = static_cast<const btCollisionObject*>(proxy->m_clientObject);
      BodyId id = obj->getUserIndex();
      if (id < 0 || size_t(id) >= impl->bodies.size()) return false;
      if (!impl->bodies[size_t(id)].enabled) return false;
      if (id == impl->occupancyBody && !withOccupancy) return false;
      return !(*skip && (*skip)(id));
    }
  };
  Callback cb(toBt(from), toBt(to));
  cb.impl = impl_.get();
  cb.skip = &skip;
  cb.withOccupancy = withOccupancy;
  impl_->world.rayTest(toBt(from), toBt(to), cb);
  RayHit hit;
  if (cb.hasHit()) {
    hit.body = cb.m_collisionObject->getUserIndex();
    hit.fraction = cb.m_closestHitFraction;
    hit.point =
        Eigen::Vector3d(cb.m_hitPointWorld.x(), cb.m_hitPointWorld.y(), cb.m_hitPointWorld.z());
  }
  return hit;
}

std::string CollisionWorld::describe(const Contact& c) const {
  auto name = [&](BodyId id) { return id >= 0 ? info(id).name : std::string("probe"); };
  char depth[32];
  std::snprintf(depth, sizeof depth, "%.1f", -c.distance * 100);
  return name(c.a) + " with " + name(c.b) + " (" + depth + " cm deep)";
}

std::string CollisionWorld::describe(const CollisionReport& report, size_t maxContacts) const {
  std::string out;
  for (size_t i = 0; i < report.contacts.size() && i < maxContacts; ++i)
    out += (i ? "; " : "") + describe(report.contacts[i]);
  if (report.contacts.size() > maxContacts)
    out += "; and " + std::to_string(report.contacts.size() - maxContacts) + " more";
  return out;
}

}  // namespace hatp::gtp
