#include "hatp/gtp/kinematics.hpp"

#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <fstream>
#include <mutex>
#include <numbers>
#include <sstream>

namespace hatp::gtp {

namespace {

// urdfdom reports parse errors through console_bridge: capture them for the exception.
class CaptureHandler : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_WARN) {
      if (!messages.empty()) messages += "; ";
      messages += text;
    }
  }
  std::string messages;
};

std::mutex& parseMutex() {
  static std::mutex m;
  return m;
}

Eigen::Isometry3d toIsometry(const urdf::Pose& p) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  Eigen::Quaterniond q(p.rotation.w, p.rotation.x, p.rotation.y, p.rotation.z);
  t.linear() = q.normalized().toRotationMatrix();
  return t;
}

std::string num(double v) {
  std::ostringstream s;
  s.precision(3);
  s << v;
  return s.str();
}

}  // namespace

Eigen::Isometry3d jointTransform(const JointInfo& joint, double q) {
  switch (joint.type) {
    case JointType::Fixed:
      return joint.origin;
    case JointType::Revolute:
    case JointType::Continuous:
      return joint.origin * Eigen::AngleAxisd(q, joint.axis);
    case JointType::Prismatic:
      return joint.origin * Eigen::Translation3d(joint.axis * q);
  }
  return joint.origin;
}

RobotModel RobotModel::fromUrdf(const std::string& xml, const std::string& source) {
  urdf::ModelInterfaceSharedPtr urdfModel;
  std::string messages;
  {
    std::lock_guard lock(parseMutex());
    CaptureHandler capture;
    console_bridge::OutputHandler* previous = console_bridge::getOutputHandler();
    console_bridge::useOutputHandler(&capture);
    try {
      urdfModel = urdf::parseURDF(xml);
    } catch (const std::exception& e) {
      capture.messages += e.what();
    }
    console_bridge::useOutputHandler(previous);
    messages = capture.messages;
  }
  if (!urdfModel)
    throw ModelError("URDF " + source + " does not parse" +
                     (messages.empty() ? std::string() : ": " + messages));
  RobotModel m;
  m.name_ = urdfModel->getName();
  m.source_ = source;
  urdf::LinkConstSharedPtr root = urdfModel->getRoot();
  if (!root) throw ModelError("URDF " + source + " has no root link");

  // Breadth first from the root: parents before children.
  std::deque<std::pair<urdf::LinkConstSharedPtr, int>> queue{{root, -1}};
  while (!queue.empty()) {
    auto [link, parentJoint] = queue.front();
    queue.pop_front();
    int index = int(m.links_.size());
    LinkInfo info;
    info.name = link->name;
    info.parentJoint = parentJoint;
    if (parentJoint >= 0) {
      info.parentLink = m.joints_[parentJoint].parentLink;
      m.joints_[parentJoint].childLink = index;
    }
    std::vector<urdf::CollisionSharedPtr> collisions = link->collision_array;
    if (collisions.empty() && link->collision) collisions.push_back(link->collision);
    for (const auto& c : collisions) {
      if (!c || !c->geometry) continue;
      CollisionElement e;
      e.origin = toIsometry(c->origin);
      switch (c->geometry->type) {
        case urdf::Geometry::BOX: {
          auto* b = static_cast<const urdf::Box*>(c->geometry.get());
          e.shape = Shape::box(b->dim.x, b->dim.y, b->dim.z);
          break;
        }
        case urdf::Geometry::CYLINDER: {
          auto* cy = static_cast<const urdf::Cylinder*>(c->geometry.get());
          e.shape = Shape::cylinder(cy->radius, cy->length);
          break;
        }
        case urdf::Geometry::SPHERE: {
          auto* s = static_cast<const urdf::Sphere*>(c->geometry.get());
          e.shape = Shape::sphere(s->radius);
          break;
        }
        default:
          ++m.skippedMeshes_;
          continue;
      }
      info.collisions.push_back(e);
    }
    m.links_.push_back(std::move(info));
    for (const auto& j : link->child_joints) {
      JointInfo ji;
      ji.name = j->name;
      ji.parentLink = index;
      ji.origin = toIsometry(j->parent_to_joint_origin_transform);
      if (j->mimic)
        throw ModelError("URDF " + source + ": joint '" + j->name +
                         "' is a mimic joint, which is not supported");
      switch (j->type) {
        case urdf::Joint::FIXED:
          ji.type = JointType::Fixed;
          break;
        case urdf::Joint::REVOLUTE:
          ji.type = JointType::Revolute;
          break;
        case urdf::Joint::CONTINUOUS:
          ji.type = JointType::Continuous;
          break;
        case urdf::Joint::PRISMATIC:
          ji.type = JointType::Prismatic;
          break;
        default:
          throw ModelError("URDF " + source + ": joint '" + j->name +
                           "' is floating or planar; the base pose (x, y, theta) moves the "
                           "root, joints must be fixed, revolute, continuous or prismatic");
      }
      if (ji.type != JointType::Fixed) {
        Eigen::Vector3d axis(j->axis.x, j->axis.y, j->axis.z);
        if (axis.norm() < 1e-9)
          throw ModelError("URDF " + source + ": joint '" + j->name + "' has a zero axis");
        ji.axis = axis.normalized();
        if (ji.type == JointType::Continuous) {
          ji.lower = -std::numbers::pi;
          ji.upper = std::numbers::pi;
        } else {
          if (!j->limits || !(j->limits->lower < j->limits->upper))
            throw ModelError("URDF " + source + ": joint '" + j->name +
                             "' needs limits with lower < upper");
          ji.lower = j->limits->lower;
          ji.upper = j->limits->upper;
        }
        ji.variable = int(m.variableJoints_.size());
        m.variableJoints_.push_back(int(m.joints_.size()));
      }
      m.links_[index].childJoints.push_back(int(m.joints_.size()));
      m.joints_.push_back(std::move(ji));
      auto child = urdfModel->getLink(j->child_link_name);
      if (!child)
        throw ModelError("URDF " + source + ": joint '" + j->name + "' names no child link");
      queue.emplace_back(child, int(m.joints_.size()) - 1);
    }
  }
  m.lower_.resize(Eigen::Index(m.variableJoints_.size()));
  m.upper_.resize(Eigen::Index(m.variableJoints_.size()));
  for (size_t v = 0; v < m.variableJoints_.size(); ++v) {
    m.lower_[Eigen::Index(v)] = m.joints_[m.variableJoints_[v]].lower;
    m.upper_[Eigen::Index(v)] = m.joints_[m.variableJoints_[v]].upper;
  }
  return m;
}

RobotModel RobotModel::fromUrdfFile(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw ModelError("cannot read URDF file '" + file.string() + "'");
  std::ostringstream s;
  s << in.rdbuf();
  return fromUrdf(s.str(), file.string());
}

int RobotModel::linkIndex(const std::string& name) const {
  for (size_t i = 0; i < links_.size(); ++i)
    if (links_[i].name == name) return int(i);
  return -1;
}

int RobotModel::jointIndex(const std::string& name) const {
  for (size_t i = 0; i < joints_.size(); ++i)
    if (joints_[i].name == name) return int(i);
  return -1;
}

int RobotModel::variableIndex(const std::string& joint) const {
  int j = jointIndex(joint);
  return j < 0 ? -1 : joints_[j].variable;
}

Eigen::VectorXd RobotModel::clamp(const Eigen::VectorXd& q) const {
  Eigen::VectorXd out = q;
  for (Eigen::Index i = 0; i < out.size(); ++i) {
    if (isContinuous(int(i)))
      out[i] = wrapAngle(out[i]);
    else
      out[i] = std::clamp(out[i], lower_[i], upper_[i]);
  }
  return out;
}

bool RobotModel::withinLimits(const Eigen::VectorXd& q, double tolerance) const {
  if (q.size() != Eigen::Index(variableCount())) return false;
  for (Eigen::Index i = 0; i < q.size(); ++i) {
    if (isContinuous(int(i))) continue;
    if (q[i] < lower_[i] - tolerance || q[i] > upper_[i] + tolerance) return false;
  }
  return true;
}

void RobotModel::linkPoses(const Eigen::VectorXd& q, std::vector<Eigen::Isometry3d>& out) const {
  out.resize(links_.size());
  out[0] = Eigen::Isometry3d::Identity();
  for (size_t i = 1; i < links_.size(); ++i) {
    const JointInfo& j = joints_[links_[i].parentJoint];
    out[i] = out[j.parentLink] * jointTransform(j, j.variable >= 0 ? q[j.variable] : 0.0);
  }
}

Eigen::Isometry3d RobotModel::linkPose(const Eigen::VectorXd& q, int link) const {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  while (link > 0) {
    const JointInfo& j = joints_[links_[link].parentJoint];
    t = jointTransform(j, j.variable >= 0 ? q[j.variable] : 0.0) * t;
    link = j.parentLink;
  }
  return t;
}

std::vector<std::pair<int, int>> RobotModel::adjacentLinkPairs() const {
  std::vector<std::pair<int, int>> out;
  auto add = [&](int a, int b) {
    auto p = std::minmax(a, b);
    if (std::find(out.begin(), out.end(), std::pair<int, int>(p)) == out.end()) out.emplace_back(p);
  };
  for (size_t i = 1; i < links_.size(); ++i) {
    add(int(i), links_[i].parentLink);
    if (links_[i].collisions.empty()) continue;
    int a = links_[i].parentLink;
    while (a >= 0 && links_[a].collisions.empty()) a = links_[a].parentLink;
    if (a >= 0) add(int(i), a);
  }
  return out;
}

KinematicChain RobotModel::chain(const std::string& baseLink, const std::string& tipLink,
                                 const Eigen::Isometry3d& tool) const {
  int base = baseLink.empty() ? 0 : linkIndex(baseLink);
  int tip = linkIndex(tipLink);
  if (base < 0) throw ModelError("model '" + name_ + "' has no link '" + baseLink + "'");
  if (tip < 0) throw ModelError("model '" + name_ + "' has no link '" + tipLink + "'");
  std::vector<int> path;  // joints, tip to base
  for (int l = tip; l != base; l = links_[l].parentLink) {
    if (l <= 0)
      throw ModelError("model '" + name_ + "': link '" + links_[base].name +
                       "' is not an ancestor of '" + tipLink + "'");
    path.push_back(links_[l].parentJoint);
  }
  std::reverse(path.begin(), path.end());
  KinematicChain c;
  c.model_ = this;
  c.baseLink_ = base;
  c.tipLink_ = tip;
  c.tool_ = tool;
  Eigen::Isometry3d fixed = Eigen::Isometry3d::Identity();
  for (int ji : path) {
    const JointInfo& j = joints_[ji];
    if (j.type == JointType::Fixed) {
      fixed = fixed * j.origin;
      continue;
    }
    KinematicChain::Segment s;
    s.before = fixed * j.origin;
    s.axis = j.axis;
    s.prismatic = j.type == JointType::Prismatic;
    c.segments_.push_back(s);
    c.variables_.push_back(j.variable);
    c.continuous_.push_back(j.type == JointType::Continuous);
    fixed = Eigen::Isometry3d::Identity();
  }
  c.tail_ = fixed * tool;
  size_t n = c.segments_.size();
  c.lower_.resize(Eigen::Index(n));
  c.upper_.resize(Eigen::Index(n));
  for (size_t i = 0; i < n; ++i) {
    c.lower_[Eigen::Index(i)] = lower_[c.variables_[i]];
    c.upper_[Eigen::Index(i)] = upper_[c.variables_[i]];
  }
  if (n > 0) {
    c.reachCenter_ = c.segments_[0].before.translation();
    double reach = c.tail_.translation().norm();
    for (size_t i = 0; i < n; ++i) {
      if (i > 0) reach += c.segments_[i].before.translation().norm();
      if (c.segments_[i].prismatic)
        reach += std::max(std::abs(c.lower_[Eigen::Index(i)]), std::abs(c.upper_[Eigen::Index(i)]));
    }
    c.maxReach_ = reach;
  } else {
    c.reachCenter_ = c.tail_.translation();
  }
  return c;
}

Eigen::VectorXd KinematicChain::extract(const Eigen::VectorXd& modelQ) const {
  Eigen::VectorXd q(Eigen::Index(variables_.size()));
  for (size_t i = 0; i < variables_.size(); ++i) q[Eigen::Index(i)] = modelQ[variables_[i]];
  return q;
}

void KinematicChain::insert(const Eigen::VectorXd& chainQ, Eigen::VectorXd& modelQ) const {
  for (size_t i = 0; i < variables_.size(); ++i) modelQ[variables_[i]] = chainQ[Eigen::Index(i)];
}

Eigen::VectorXd KinematicChain::clamp(const Eigen::VectorXd& chainQ) const {
  Eigen::VectorXd q = chainQ;
  for (Eigen::Index i = 0; i < q.size(); ++i)
    q[i] = continuous_[size_t(i)] ? wrapAngle(q[i]) : std::clamp(q[i], lower_[i], upper_[i]);
  return q;
}

Eigen::Isometry3d KinematicChain::forward(const Eigen::VectorXd& chainQ, Jacobian* jacobian) const {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  const size_t n = segments_.size();
  // Joint axes and positions in the base frame, for the Jacobian.
  Eigen::Matrix<double, 3, Eigen::Dynamic> axes(3, Eigen::Index(n)), origins(3, Eigen::Index(n));
  for (size_t i = 0; i < n; ++i) {
    const Segment& s = segments_[i];
    t = t * s.before;
    double q = chainQ[Eigen::Index(i)];
    if (jacobian) {
      axes.col(Eigen::Index(i)) = t.linear() * s.axis;
      origins.col(Eigen::Index(i)) = t.translation();
    }
    if (s.prismatic)
      t.translation() += t.linear() * (s.axis * q);
    else
      t.linear() = t.linear() * Eigen::AngleAxisd(q, s.axis).toRotationMatrix();
  }
  t = t * tail_;
  if (jacobian) {
    jacobian->resize(6, Eigen::Index(n));
    const Eigen::Vector3d p = t.translation();
    for (size_t i = 0; i < n; ++i) {
      Eigen::Index c = Eigen::Index(i);
      Eigen::Vector3d z = axes.col(c);
      if (segments_[i].prismatic) {
        jacobian->col(c) << z, Eigen::Vector3d::Zero();
      } else {
        jacobian->col(c) << z.cross(p - origins.col(c)), z;
      }
    }
  }
  return t;
}

Eigen::Vector3d rotationError(const Eigen::Matrix3d& target, const Eigen::Matrix3d& current) {
  Eigen::AngleAxisd aa(target * current.transpose());
  return aa.angle() * aa.axis();
}

IkResult solveIk(const KinematicChain& chain, const Eigen::Isometry3d& target,
                 const Eigen::VectorXd& seedQ, const IkOptions& options) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  const Eigen::Index n = Eigen::Index(chain.dof());
  IkResult result;
  result.q = seedQ.size() == n ? chain.clamp(seedQ) : chain.clamp(Eigen::VectorXd::Zero(n));
  if (n == 0) {
    result.reason = "the chain has no movable joint";
    return result;
  }
  const double distance = (target.translation() - chain.reachCenter()).norm();
  if (distance > chain.maxReach() + options.positionTolerance) {
    result.positionError = distance - chain.maxReach();
    result.reason = "target out of reach: " + num(distance) +
                    " m from the first joint, the chain reaches at most " + num(chain.maxReach()) +
                    " m";
    return result;
  }

  const int rows = options.orientation ? 6 : 3;
  const double lambda2 = options.damping * options.damping;
  Rng rng(options.seed);
  double bestCost = std::numeric_limits<double>::infinity();
  Eigen::VectorXd q = result.q;
  KinematicChain::Jacobian jac;
  Eigen::Matrix<double, 6, 1> err;

  for (int attempt = 0; attempt <= options.restarts; ++attempt) {
    if (attempt > 0) {
      if (options.timeLimit > 0 &&
          std::chrono::duration<double>(Clock::now() - start).count() > options.timeLimit)
        break;
      for (Eigen::Index i = 0; i < n; ++i) q[i] = rng.uniform(chain.lower()[i], chain.upper()[i]);
    }
    ++result.attempts;
    double lastNorm = std::numeric_limits<double>::infinity();
    int stalled = 0;
    for (int it = 0; it < options.maxIterations; ++it) {
      ++result.iterations;
      Eigen::Isometry3d pose = chain.forward(q, &jac);
      err.head<3>() = target.translation() - pose.translation();
      err.tail<3>() = rotationError(target.linear(), pose.linear());
      const double pe = err.head<3>().norm();
      const double oe = err.tail<3>().norm();
      const double cost = pe + (options.orientation ? 0.1 * oe : 0.0);
      if (cost < bestCost) {
        bestCost = cost;
        result.q = q;
        result.positionError = pe;
        result.orientationError = oe;
      }
      if (pe <= options.positionTolerance &&
          (!options.orientation || oe <= options.orientationTolerance)) {
        if (options.accept && !options.accept(q)) {
          ++result.rejected;
          break;
        }
        result.ok = true;
        result.q = q;
        result.positionError = pe;
        result.orientationError = oe;
        result.reason.clear();
        return result;
      }
      // Damped least squares: dq = J^T (J J^T + lambda^2 I)^-1 e.
      Eigen::VectorXd dq;
      if (rows == 6) {
        Eigen::Matrix<double, 6, 6> a = jac * jac.transpose();
        a.diagonal().array() += lambda2;
        dq = jac.transpose() * a.ldlt().solve(err);
      } else {
        auto jp = jac.topRows<3>();
        Eigen::Matrix3d a = jp * jp.transpose();
        a.diagonal().array() += lambda2;
        dq = jp.transpose() * a.ldlt().solve(err.head<3>());
      }
      const double biggest = dq.cwiseAbs().maxCoeff();
      if (biggest > options.maxStep) dq *= options.maxStep / biggest;
      q = chain.clamp(q + dq);
      // Give up on this start when the error stops shrinking (a joint limit or a local minimum).
      const double norm = rows == 6 ? err.norm() : pe;
      if (norm > lastNorm * 0.999) {
        if (++stalled >= 8) break;
      } else {
        stalled = 0;
      }
      lastNorm = std::min(lastNorm, norm);
    }
  }
  result.ok = false;
  result.reason =
      "no solution in " + std::to_string(result.attempts) + " attempts (best: position error " +
      num(result.positionError) + " m" +
      (options.orientation ? ", orientation error " + num(result.orientationError) + " rad"
                           : std::string()) +
      ")";
  if (result.rejected > 0)
    result.reason +=
        "; " + std::to_string(result.rejected) + " solutions were refused by the acceptance test";
  return result;
}

}  // namespace hatp::gtp
