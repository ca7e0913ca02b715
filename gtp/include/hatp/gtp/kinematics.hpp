#pragma once
// Robot models from URDF (urdfdom), forward kinematics with Eigen, kinematic chains and a
// damped-least-squares inverse kinematics solver with joint limits and seeded random restarts.
//
// A model's frame is its URDF root link: the planar base pose (x, y, theta) places the root in
// the world, the joints do the rest. Floating and planar joints are refused (the base pose plays
// their part); mimic joints are refused too.
#include <Eigen/Geometry>
#include <filesystem>
#include <functional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "hatp/gtp/geometry.hpp"

namespace hatp::gtp {

class ModelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class JointType { Fixed, Revolute, Continuous, Prismatic };

struct CollisionElement {
  Shape shape;
  Eigen::Isometry3d origin = Eigen::Isometry3d::Identity();  // in the link's frame
};

struct LinkInfo {
  std::string name;
  int parentJoint = -1;  // -1: the root
  int parentLink = -1;
  std::vector<int> childJoints;
  std::vector<CollisionElement> collisions;  // primitives only (meshes are skipped)
};

struct JointInfo {
  std::string name;
  JointType type = JointType::Fixed;
  int parentLink = -1;
  int childLink = -1;
  Eigen::Isometry3d origin = Eigen::Isometry3d::Identity();  // parent link -> joint frame
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();           // unit, in the joint frame
  double lower = 0, upper = 0;  // continuous joints: -pi, pi (for sampling only)
  int variable = -1;            // index in the joint vector, -1 for fixed joints
};

class KinematicChain;

class RobotModel {
 public:
  // Throws ModelError with urdfdom's own message when the document does not parse.
  static RobotModel fromUrdf(const std::string& xml, const std::string& source = "<inline>");
  static RobotModel fromUrdfFile(const std::filesystem::path& file);

  const std::string& name() const { return name_; }
  const std::vector<LinkInfo>& links() const { return links_; }     // parents before children
  const std::vector<JointInfo>& joints() const { return joints_; }  // same order as child links
  size_t variableCount() const { return variableJoints_.size(); }
  const JointInfo& variableJoint(int variable) const { return joints_[variableJoints_[variable]]; }
  int linkIndex(const std::string& name) const;       // -1 when absent
  int jointIndex(const std::string& name) const;      // -1 when absent
  int variableIndex(const std::string& joint) const;  // -1 when absent or fixed
  const Eigen::VectorXd& lowerLimits() const { return lower_; }
  const Eigen::VectorXd& upperLimits() const { return upper_; }
  bool isContinuous(int variable) const {
    return variableJoint(variable).type == JointType::Continuous;
  }
  // Clamps into the limits; continuous joints are wrapped into [-pi, pi).
  Eigen::VectorXd clamp(const Eigen::VectorXd& q) const;
  bool withinLimits(const Eigen::VectorXd& q, double tolerance = 1e-9) const;
  // All zeros, clamped into the limits.
  Eigen::VectorXd neutral() const { return clamp(Eigen::VectorXd::Zero(variableCount())); }

  // Every link's pose in the model frame, indexed like links().
  void linkPoses(const Eigen::VectorXd& q, std::vector<Eigen::Isometry3d>& out) const;
  Eigen::Isometry3d linkPose(const Eigen::VectorXd& q, int link) const;

  // Link pairs whose self-collision is ignored by default: parent and child, and a link with
  // geometry and its nearest ancestor with geometry (links without geometry are see-through).
  std::vector<std::pair<int, int>> adjacentLinkPairs() const;

  // The chain from `baseLink` (which must be an ancestor of `tipLink`) to `tipLink` * tool.
  // Throws ModelError when the links are unknown or not on one branch.
  KinematicChain chain(const std::string& baseLink, const std::string& tipLink,
                       const Eigen::Isometry3d& tool = Eigen::Isometry3d::Identity()) const;

  size_t skippedMeshes() const { return skippedMeshes_; }
  const std::string& source() const { return source_; }

 private:
  std::string name_, source_;
  std::vector<LinkInfo> links_;
  std::vector<JointInfo> joints_;
  std::vector<int> variableJoints_;
  Eigen::VectorXd lower_, upper_;
  size_t skippedMeshes_ = 0;
};

// The joint transform: origin * motion(q).
Eigen::Isometry3d jointTransform(const JointInfo& joint, double q);

// A serial chain of a model, with its own compact joint vector (the chain's movable joints, from
// base to tip). Poses are in the base link's frame. Keeps a pointer to the model.
class KinematicChain {
 public:
  using Jacobian = Eigen::Matrix<double, 6, Eigen::Dynamic>;

  const RobotModel& model() const { return *model_; }
  int baseLink() const { return baseLink_; }
  int tipLink() const { return tipLink_; }
  const Eigen::Isometry3d& tool() const { return tool_; }
  size_t dof() const { return segments_.size(); }
  // The model variable of each chain joint.
  const std::vector<int>& variables() const { return variables_; }
  const Eigen::VectorXd& lower() const { return lower_; }
  const Eigen::VectorXd& upper() const { return upper_; }
  bool isContinuous(size_t i) const { return continuous_[i]; }

  Eigen::VectorXd extract(const Eigen::VectorXd& modelQ) const;
  void insert(const Eigen::VectorXd& chainQ, Eigen::VectorXd& modelQ) const;
  Eigen::VectorXd clamp(const Eigen::VectorXd& chainQ) const;

  // base -> tool. With `jacobian`, also the geometric Jacobian (rows: linear, angular) in the
  // base frame, referred to the tool point.
  Eigen::Isometry3d forward(const Eigen::VectorXd& chainQ, Jacobian* jacobian = nullptr) const;

  // An upper bound of the distance from the first movable joint to the tool point, and that
  // joint's position (it does not depend on the chain's joints): targets farther than this are
  // out of reach whatever the joints.
  double maxReach() const { return maxReach_; }
  const Eigen::Vector3d& reachCenter() const { return reachCenter_; }

 private:
  friend class RobotModel;
  struct Segment {
    Eigen::Isometry3d before;  // fixed transform from the previous segment's motion to this one
    Eigen::Vector3d axis;
    bool prismatic = false;
  };
  const RobotModel* model_ = nullptr;
  int baseLink_ = -1, tipLink_ = -1;
  Eigen::Isometry3d tool_ = Eigen::Isometry3d::Identity();
  std::vector<Segment> segments_;
  Eigen::Isometry3d tail_ = Eigen::Isometry3d::Identity();  // last motion -> tool
  std::vector<int> variables_;
  std::vector<bool> continuous_;
  Eigen::VectorXd lower_, upper_;
  double maxReach_ = 0;
  Eigen::Vector3d reachCenter_ = Eigen::Vector3d::Zero();
};

struct IkOptions {
  bool orientation = true;             // false: position only
  double positionTolerance = 1e-4;     // m
  double orientationTolerance = 1e-3;  // rad
  int maxIterations = 100;             // per attempt
  int restarts = 30;                   // random restarts after the attempt from the seed
  double damping = 0.05;               // lambda of (J J^T + lambda^2 I)
  double maxStep = 0.4;                // largest joint change per iteration (rad or m)
  uint64_t seed = 1;                   // for the restarts
  double timeLimit = 0;                // s, 0: none
  // Extra condition on a solution (e.g. collision-free); a rejected solution counts as a
  // failed attempt.
  std::function<bool(const Eigen::VectorXd& chainQ)> accept;
};

struct IkResult {
  bool ok = false;
  Eigen::VectorXd q;  // chain joints: the solution, or the best attempt
  double positionError = 0;
  double orientationError = 0;
  int attempts = 0;
  int iterations = 0;  // in all attempts
  int rejected = 0;    // solutions refused by `accept`
  std::string reason;  // when !ok
};

// Target and result in the chain's base frame. `seedQ` (chain joints) starts the first attempt.
IkResult solveIk(const KinematicChain& chain, const Eigen::Isometry3d& target,
                 const Eigen::VectorXd& seedQ, const IkOptions& options = {});

// The rotation error as a rotation vector: log(target * current^T).
Eigen::Vector3d rotationError(const Eigen::Matrix3d& target, const Eigen::Matrix3d& current);

}  // namespace hatp::gtp
