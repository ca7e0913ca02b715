#pragma once
// Small geometric vocabulary shared by the GTP: planar base poses, primitive shapes, poses from
// xyz + roll/pitch/yaw, and a reproducible random number generator.
#include <Eigen/Geometry>
#include <cstdint>
#include <random>
#include <string>

namespace hatp::gtp {

// A planar base pose in the world frame: position on the floor and heading about +z.
struct Pose2 {
  double x = 0;
  double y = 0;
  double theta = 0;
  bool operator==(const Pose2&) const = default;
  Eigen::Isometry3d toIsometry() const;
};

// Wraps an angle into [-pi, pi).
double wrapAngle(double a);

// Rotation from fixed-axis roll, pitch, yaw (URDF's convention: R = Rz(yaw) Ry(pitch) Rx(roll)).
Eigen::Matrix3d rotationFromRpy(const Eigen::Vector3d& rpy);
Eigen::Isometry3d poseFromXyzRpy(const Eigen::Vector3d& xyz, const Eigen::Vector3d& rpy);

// A primitive collision shape in its own frame (centred on the origin; cylinders along z).
struct Shape {
  enum class Type { Box, Cylinder, Sphere };
  Type type = Type::Box;
  Eigen::Vector3d size = Eigen::Vector3d::Zero();  // box: full extents
  double radius = 0;                               // cylinder, sphere
  double length = 0;                               // cylinder: along z

  static Shape box(double x, double y, double z);
  static Shape cylinder(double radius, double length);
  static Shape sphere(double radius);
  // Half extents of the shape's bounding box in its own frame.
  Eigen::Vector3d halfExtents() const;
  bool operator==(const Shape&) const = default;
};
const char* toString(Shape::Type type);

// A seeded generator whose sequences are the same on every platform (std::mt19937_64 is fully
// specified; the std distributions are not, so they are not used).
class Rng {
 public:
  explicit Rng(uint64_t seed = 1) : engine_(seed) {}
  // Uniform in [0, 1).
  double uniform01() { return double(engine_() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform01(); }
  uint64_t next() { return engine_(); }

 private:
  std::mt19937_64 engine_;
};

}  // namespace hatp::gtp
