#pragma once
// The occupancy map shared by all agents: an OctoMap octree (octomap::OcTree), loadable from
// .bt/.ot files and updated by voxel updates or point clouds. Every change bumps version(), by
// which the collision world knows when to rebuild its copy of the occupied voxels.
#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <vector>

namespace octomap {
class OcTree;
}

namespace hatp::gtp {

class OccupancyMap {
 public:
  explicit OccupancyMap(double resolution = 0.05);
  ~OccupancyMap();
  OccupancyMap(const OccupancyMap&) = delete;
  OccupancyMap& operator=(const OccupancyMap&) = delete;

  // Throws std::runtime_error when the file cannot be read or holds no OcTree.
  static std::unique_ptr<OccupancyMap> load(const std::filesystem::path& file);
  // .bt (binary, occupied/free only) or .ot (full probabilities), by the extension.
  void save(const std::filesystem::path& file) const;

  double resolution() const;
  uint64_t version() const { return version_; }
  size_t occupiedCount() const;  // occupied leaves (a pruned leaf counts once)

  // Sets the voxel containing `p` to occupied or free with full confidence.
  void setVoxel(const Eigen::Vector3d& p, bool occupied);
  // A sensor-like update: one hit or miss in log-odds (OctoMap's updateNode).
  void updateVoxel(const Eigen::Vector3d& p, bool occupied);
  // Sets every voxel whose centre lies in the box.
  void setBox(const Eigen::AlignedBox3d& box, bool occupied);
  // Integrates a point cloud seen from `origin` (free space along each ray, a hit at its end);
  // points farther than maxRange (< 0: no limit) are cut to misses.
  void insertPointCloud(std::span<const Eigen::Vector3d> points, const Eigen::Vector3d& origin,
                        double maxRange = -1);
  void clear();

  // False for free and unknown space.
  bool isOccupied(const Eigen::Vector3d& p) const;

  struct Voxel {
    Eigen::Vector3d center;
    double size;
  };
  std::vector<Voxel> occupiedVoxels() const;
  // The bounding box of the occupied voxels (empty box when none).
  Eigen::AlignedBox3d occupiedBounds() const;

  // The first occupied voxel along the segment from -> to (unknown space counts as free):
  // the distance from `from` to where the ray enters that voxel, or nullopt when the segment
  // is clear.
  std::optional<double> castRay(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const;

  octomap::OcTree& tree() { return *tree_; }
  const octomap::OcTree& tree() const { return *tree_; }
  // After changing tree() directly.
  void touch() { ++version_; }

 private:
  explicit OccupancyMap(std::unique_ptr<octomap::OcTree> tree);
  std::unique_ptr<octomap::OcTree> tree_;
  uint64_t version_ = 1;
};

}  // namespace hatp::gtp
