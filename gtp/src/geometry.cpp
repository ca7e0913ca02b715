#include "hatp/gtp/geometry.hpp"

#include <cmath>
#include <numbers>

namespace hatp::gtp {

Eigen::Isometry3d Pose2::toIsometry() const {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = Eigen::Vector3d(x, y, 0);
  t.linear() = Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return t;
}

double wrapAngle(double a) {
  constexpr double kTwoPi = 2 * std::numbers::pi;
  a = std::fmod(a + std::numbers::pi, kTwoPi);
  if (a < 0) a += kTwoPi;
  return a - std::numbers::pi;
}

Eigen::Matrix3d rotationFromRpy(const Eigen::Vector3d& rpy) {
  return (Eigen::AngleAxisd(rpy.z(), Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(rpy.y(), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(rpy.x(), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

Eigen::Isometry3d poseFromXyzRpy(const Eigen::Vector3d& xyz, const Eigen::Vector3d& rpy) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = xyz;
  t.linear() = rotationFromRpy(rpy);
  return t;
}

Shape Shape::box(double x, double y, double z) {
  Shape s;
  s.type = Type::Box;
  s.size = Eigen::Vector3d(x, y, z);
  return s;
}

Shape Shape::cylinder(double radius, double length) {
  Shape s;
  s.type = Type::Cylinder;
  s.radius = radius;
  s.length = length;
  return s;
}

Shape Shape::sphere(double radius) {
  Shape s;
  s.type = Type::Sphere;
  s.radius = radius;
  return s;
}

Eigen::Vector3d Shape::halfExtents() const {
  switch (type) {
    case Type::Box:
      return size / 2;
    case Type::Cylinder:
      return Eigen::Vector3d(radius, radius, length / 2);
    case Type::Sphere:
      return Eigen::Vector3d::Constant(radius);
  }
  return Eigen::Vector3d::Zero();
}

const char* toString(Shape::Type type) {
  switch (type) {
    case Shape::Type::Box:
      return "box";
    case Shape::Type::Cylinder:
      return "cylinder";
    case Shape::Type::Sphere:
      return "sphere";
  }
  return "?";
}

}  // namespace hatp::gtp
