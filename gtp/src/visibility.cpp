#include "hatp/gtp/visibility.hpp"

#include <cmath>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>

#include "hatp/gtp/world.hpp"

namespace hatp::gtp {

namespace {

// Points of the object to look at, in its frame: the centre and points near the corners.
std::vector<Eigen::Vector3d> samplePoints(const Shape& s) {
  std::vector<Eigen::Vector3d> pts{Eigen::Vector3d::Zero()};
  const double k = 0.8;
  switch (s.type) {
    case Shape::Type::Box: {
      Eigen::Vector3d h = k * s.size / 2;
      for (int c = 0; c < 8; ++c)
        pts.emplace_back((c & 1) ? h.x() : -h.x(), (c & 2) ? h.y() : -h.y(),
                         (c & 4) ? h.z() : -h.z());
      break;
    }
    case Shape::Type::Cylinder: {
      double r = k * s.radius, h = k * s.length / 2;
      pts.emplace_back(0, 0, h);
      pts.emplace_back(0, 0, -h);
      for (int i = 0; i < 4; ++i) {
        double a = i * std::numbers::pi / 2;
        pts.emplace_back(r * std::cos(a), r * std::sin(a), 0);
      }
      break;
    }
    case Shape::Type::Sphere: {
      double r = k * s.radius;
      for (int i = 0; i < 3; ++i) {
        Eigen::Vector3d d = Eigen::Vector3d::Zero();
        d[i] = r;
        pts.push_back(d);
        pts.push_back(-d);
      }
      break;
    }
  }
  return pts;
}

// Whether p (world) lies in the object's bounding box grown by `grow`.
bool insideObject(const Object& o, const Eigen::Vector3d& p, double grow) {
  Eigen::Vector3d local = o.pose.inverse() * p;
  Eigen::Vector3d h = o.shape.halfExtents() + Eigen::Vector3d::Constant(grow);
  return (local.cwiseAbs().array() <= h.array()).all();
}

struct Ray {
  bool clear = true;
  std::string blocker;
};

Ray castOne(GeometricWorld& world, int viewer, const Eigen::Vector3d& eye,
            const Eigen::Vector3d& point, int ignoreObject, bool useOccupancy) {
  Ray ray;
  CollisionWorld& cw = world.collision();
  const BodyId ignoreBody = ignoreObject >= 0 ? world.object(ignoreObject).body : -1;
  auto skip = [&](BodyId id) {
    if (id == ignoreBody) return true;
    const BodyInfo& info = cw.info(id);
    return info.kind == BodyKind::AgentLink && info.owner == viewer;
  };
  CollisionWorld::RayHit hit = cw.rayCast(eye, point, skip, /*withOccupancy=*/false);
  if (hit.body >= 0) {
    ray.clear = false;
    ray.blocker = cw.info(hit.body).name;
    return ray;
  }
  if (useOccupancy) {
    const OccupancyMap& map = world.occupancy();
    if (auto d = map.castRay(eye, point)) {
      const double length = (point - eye).norm();
      const Eigen::Vector3d dir = (point - eye) / length;
      const double res = map.resolution();
      // Voxels of the target itself (a sensed map holds the object too) do not block.
      bool own = ignoreObject >= 0 &&
                 insideObject(world.object(ignoreObject), eye + dir * (*d + res / 2), res);
      if (!own && *d < length) {
        ray.clear = false;
        ray.blocker = "occupancy map";
      }
    }
  }
  return ray;
}

}  // namespace

nlohmann::json VisibilityResult::toJson() const {
  nlohmann::json j;
  j["visible"] = visible;
  j["fraction"] = fraction;
  j["rays"] = rays;
  if (!visible) j["reason"] = reason;
  if (!blocker.empty()) j["blocker"] = blocker;
  j["eye"] = {eye.x(), eye.y(), eye.z()};
  return j;
}

bool lineOfSight(GeometricWorld& world, int viewer, const Eigen::Vector3d& point, int ignoreObject,
                 bool useOccupancy, std::string* blocker) {
  Ray r = castOne(world, viewer, world.eyePosition(viewer), point, ignoreObject, useOccupancy);
  if (blocker) *blocker = r.blocker;
  return r.clear;
}

VisibilityResult canSee(GeometricWorld& world, int viewer, int object,
                        const VisibilityOptions& options) {
  VisibilityResult result;
  const Agent& a = world.agent(viewer);
  const Object& o = world.object(object);
  if (!a.eye) {
    result.reason = "agent '" + a.name + "' has no eye in the scene";
    return result;
  }
  result.eye = world.eyePosition(viewer);
  const double distance = (o.pose.translation() - result.eye).norm();
  if (distance > options.maxDistance) {
    std::ostringstream s;
    s.precision(3);
    s << "'" << o.name << "' is " << distance << " m away, farther than " << options.maxDistance
      << " m";
    result.reason = s.str();
    return result;
  }
  if (options.useOccupancy) world.collision().syncOccupancy();
  const Eigen::Vector3d forward = world.linkPose(viewer, a.eye->link).linear().col(0);
  int clear = 0, outside = 0;
  for (const auto& local : samplePoints(o.shape)) {
    Eigen::Vector3d p = o.pose * local;
    ++result.rays;
    if (options.fieldOfView < std::numbers::pi) {
      Eigen::Vector3d d = (p - result.eye).normalized();
      if (std::acos(std::clamp(d.dot(forward), -1.0, 1.0)) > options.fieldOfView) {
        ++outside;
        continue;
      }
    }
    Ray r = castOne(world, viewer, result.eye, p, object, options.useOccupancy);
    if (r.clear)
      ++clear;
    else if (result.blocker.empty())
      result.blocker = r.blocker;
  }
  result.fraction = result.rays ? double(clear) / result.rays : 0;
  result.visible = clear > 0 && result.fraction + 1e-9 >= options.minVisibleFraction;
  if (!result.visible) {
    std::ostringstream s;
    s << "'" << a.name << "' cannot see '" << o.name << "': " << clear << " of " << result.rays
      << " rays clear";
    if (!result.blocker.empty()) s << ", blocked by " << result.blocker;
    if (outside) s << ", " << outside << " outside the field of view";
    result.reason = s.str();
  }
  return result;
}

}  // namespace hatp::gtp
