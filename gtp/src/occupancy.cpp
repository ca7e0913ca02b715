#include "hatp/gtp/occupancy.hpp"

#include <octomap/OcTree.h>
#include <octomap/octomap.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace hatp::gtp {

namespace {
octomap::point3d pt(const Eigen::Vector3d& v) {
  return octomap::point3d(float(v.x()), float(v.y()), float(v.z()));
}

// Entry distance of the ray from + t * dir (|dir| = 1) into an axis-aligned box, nullopt if it
// misses. A start inside the box gives 0.
std::optional<double> rayBox(const Eigen::Vector3d& from, const Eigen::Vector3d& dir,
                             const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  double t0 = 0, t1 = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i) {
    if (std::abs(dir[i]) < 1e-12) {
      if (from[i] < lo[i] || from[i] > hi[i]) return std::nullopt;
      continue;
    }
    double a = (lo[i] - from[i]) / dir[i], b = (hi[i] - from[i]) / dir[i];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
    if (t0 > t1) return std::nullopt;
  }
  return t0;
}
}  // namespace

OccupancyMap::OccupancyMap(double resolution)
    : tree_(std::make_unique<octomap::OcTree>(resolution)) {}
OccupancyMap::OccupancyMap(std::unique_ptr<octomap::OcTree> tree) : tree_(std::move(tree)) {}
OccupancyMap::~OccupancyMap() = default;

std::unique_ptr<OccupancyMap> OccupancyMap::load(const std::filesystem::path& file) {
  const std::string name = file.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec))
    throw std::runtime_error("octomap file '" + name + "' not found");
  if (file.extension() == ".bt") {
    auto tree = std::make_unique<octomap::OcTree>(0.1);
    if (!tree->readBinary(name))
      throw std::runtime_error("cannot read octomap binary file '" + name + "'");
    return std::unique_ptr<OccupancyMap>(new OccupancyMap(std::move(tree)));
  }
  if (file.extension() == ".ot") {
    std::unique_ptr<octomap::AbstractOcTree> any(octomap::AbstractOcTree::read(name));
    if (!any) throw std::runtime_error("cannot read octomap file '" + name + "'");
    auto* tree = dynamic_cast<octomap::OcTree*>(any.get());
    if (!tree)
      throw std::runtime_error("octomap file '" + name + "' holds a " + any->getTreeType() +
                               ", not an OcTree");
    any.release();
    return std::unique_ptr<OccupancyMap>(new OccupancyMap(std::unique_ptr<octomap::OcTree>(tree)));
  }
  throw std::runtime_error("octomap file '" + name + "': expected a .bt or .ot file");
}

void OccupancyMap::save(const std::filesystem::path& file) const {
  bool ok = file.extension() == ".ot" ? tree_->write(file.string())
                                      : tree_->writeBinaryConst(file.string());
  if (!ok) throw std::runtime_error("cannot write octomap file '" + file.string() + "'");
}

double OccupancyMap::resolution() const {
  return tree_->getResolution();
}

size_t OccupancyMap::occupiedCount() const {
  size_t n = 0;
  for (auto it = tree_->begin_leafs(), end = tree_->end_leafs(); it != end; ++it)
    if (tree_->isNodeOccupied(*it)) ++n;
  return n;
}

void OccupancyMap::setVoxel(const Eigen::Vector3d& p, bool occupied) {
  tree_->setNodeValue(pt(p),
                      occupied ? tree_->getClampingThresMaxLog() : tree_->getClampingThresMinLog());
  ++version_;
}

void OccupancyMap::updateVoxel(const Eigen::Vector3d& p, bool occupied) {
  tree_->updateNode(pt(p), occupied);
  ++version_;
}

void OccupancyMap::setBox(const Eigen::AlignedBox3d& box, bool occupied) {
  if (box.isEmpty()) return;
  const float value = occupied ? tree_->getClampingThresMaxLog() : tree_->getClampingThresMinLog();
  octomap::OcTreeKey lo, hi;
  if (!tree_->coordToKeyChecked(pt(box.min()), lo) || !tree_->coordToKeyChecked(pt(box.max()), hi))
    throw std::runtime_error("occupancy box outside the octree's range");
  for (unsigned x = lo[0]; x <= hi[0]; ++x)
    for (unsigned y = lo[1]; y <= hi[1]; ++y)
      for (unsigned z = lo[2]; z <= hi[2]; ++z) {
        octomap::OcTreeKey k(x, y, z);
        octomap::point3d c = tree_->keyToCoord(k);
        if (box.contains(Eigen::Vector3d(c.x(), c.y(), c.z()))) tree_->setNodeValue(k, value);
      }
  ++version_;
}

void OccupancyMap::insertPointCloud(std::span<const Eigen::Vector3d> points,
                                    const Eigen::Vector3d& origin, double maxRange) {
  octomap::Pointcloud cloud;
  cloud.reserve(points.size());
  for (const auto& p : points) cloud.push_back(pt(p));
  tree_->insertPointCloud(cloud, pt(origin), maxRange, /*lazy_eval=*/false, /*discretize=*/true);
  ++version_;
}

void OccupancyMap::clear() {
  tree_->clear();
  ++version_;
}

bool OccupancyMap::isOccupied(const Eigen::Vector3d& p) const {
  const octomap::OcTreeNode* n = tree_->search(pt(p));
  return n && tree_->isNodeOccupied(n);
}

std::vector<OccupancyMap::Voxel> OccupancyMap::occupiedVoxels() const {
  std::vector<Voxel> out;
  for (auto it = tree_->begin_leafs(), end = tree_->end_leafs(); it != end; ++it) {
    if (!tree_->isNodeOccupied(*it)) continue;
    octomap::point3d c = it.getCoordinate();
    out.push_back({Eigen::Vector3d(c.x(), c.y(), c.z()), it.getSize()});
  }
  return out;
}

Eigen::AlignedBox3d OccupancyMap::occupiedBounds() const {
  Eigen::AlignedBox3d box;  // empty
  for (const auto& v : occupiedVoxels()) {
    Eigen::Vector3d h = Eigen::Vector3d::Constant(v.size / 2);
    box.extend(v.center - h);
    box.extend(v.center + h);
  }
  return box;
}

std::optional<double> OccupancyMap::castRay(const Eigen::Vector3d& from,
                                            const Eigen::Vector3d& to) const {
  if (tree_->size() == 0) return std::nullopt;
  Eigen::Vector3d d = to - from;
  const double length = d.norm();
  if (length < 1e-9) {
    if (isOccupied(from)) return 0.0;
    return std::nullopt;
  }
  d /= length;
  octomap::point3d end;
  // Unknown cells are free; the range is the segment plus a voxel (castRay stops at cells).
  if (!tree_->castRay(pt(from), pt(d), end, /*ignoreUnknownCells=*/true,
                      length + tree_->getResolution()))
    return std::nullopt;
  // castRay gives the hit voxel's centre: find the voxel's size and where the ray enters it.
  double size = tree_->getResolution();
  for (auto it = tree_->begin_leafs_bbx(end, end), e = tree_->end_leafs_bbx(); it != e; ++it) {
    size = it.getSize();
    octomap::point3d c = it.getCoordinate();
    end = c;
    break;
  }
  Eigen::Vector3d c(end.x(), end.y(), end.z());
  Eigen::Vector3d h = Eigen::Vector3d::Constant(size / 2);
  std::optional<double> t = rayBox(from, d, c - h, c + h);
  double entry = t ? *t : (c - from).norm();
  if (entry > length) return std::nullopt;
  return entry;
}

}  // namespace hatp::gtp
