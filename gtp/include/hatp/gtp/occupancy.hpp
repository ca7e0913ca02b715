#pragma once
// The occupancy map shared by all agents: an OctoMap octree (octomap::OcTree), loadable from
// .bt/.ot files and updated by voxel updates or point clouds. Every change bumps version(), by
// which the collision world knows when to rebuild its copy of the occupied voxels.
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace octomap {
class OcTree;
}

namespace hatp::gtp {

// Where the occupancy of the map changed: voxels that became occupied and voxels that stopped
// being occupied (free or unknown), as axis-aligned boxes (one per 8x8x8-voxel block that
// changed, tight around the changed voxels of that block). Changes of probability that leave a
// voxel's occupancy as it was are not changes. Stored geometric solutions whose swept volume
// meets `occupied` may be broken; failed queries whose region meets `freed` may now succeed.
struct OccupancyChange {
  std::vector<Eigen::AlignedBox3d> occupied;
  std::vector<Eigen::AlignedBox3d> freed;
  size_t occupiedVoxels = 0;  // finest-resolution voxels that became occupied
  size_t freedVoxels = 0;     // ... that stopped being occupied
  bool empty() const { return occupiedVoxels == 0 && freedVoxels == 0; }
  // The bounding box of both lists (empty box when nothing changed).
  Eigen::AlignedBox3d bounds() const;
  void merge(const OccupancyChange& other);
};

// Bad occupancy input (a point cloud, a box): `field()` names the offending value as given by
// the caller's prefix ("points[17].z", "box.max", "points: 13 bytes"), what() says why.
class OccupancyInputError : public std::invalid_argument {
 public:
  OccupancyInputError(std::string field, const std::string& message)
      : std::invalid_argument(field + ": " + message), field_(std::move(field)) {}
  const std::string& field() const { return field_; }

 private:
  std::string field_;
};

// A compact point cloud on the wire: base64 of little-endian float32 x, y, z per point (12 bytes
// a point). Throws OccupancyInputError naming `field` when the text is not base64, or its byte
// count is not a multiple of 12, or it is empty. NaN and bounds are checked by validate...().
std::vector<float> decodePointsBase64(std::string_view text, std::string_view field = "points");
// The inverse (for clients and tests).
std::string encodePointsBase64(std::span<const float> xyz);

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
  // Sets every voxel whose centre lies in the box, with full confidence; returns what changed.
  OccupancyChange setBox(const Eigen::AlignedBox3d& box, bool occupied);
  // Forgets every voxel whose centre lies in the box: not occupied, and one hit makes it
  // occupied again, as for unknown space (OctoMap 1.9 cannot delete nodes safely: they get a
  // log-odds just below the occupancy threshold). Returns what changed.
  OccupancyChange clearBox(const Eigen::AlignedBox3d& box);
  // Integrates a point cloud seen from `origin` with OctoMap's own ray casting
  // (computeDiscreteUpdate: the endpoints are merged per voxel first, then a miss on every voxel
  // along each ray and a hit at its end, as OcTree::insertPointCloud with discretize does);
  // points farther than maxRange (< 0: no limit) are cut to misses. Returns what changed.
  OccupancyChange insertPointCloud(std::span<const Eigen::Vector3d> points,
                                   const Eigen::Vector3d& origin, double maxRange = -1);
  // The same for flat float32 xyz triples (decodePointsBase64's result); xyz.size() % 3 == 0.
  OccupancyChange insertPointCloud(std::span<const float> xyz, const Eigen::Vector3d& origin,
                                   double maxRange = -1);
  void clear();

  // Input checks before any change (nothing is applied when they throw OccupancyInputError):
  // a cloud of at least one point, xyz.size() a multiple of 3, every coordinate finite and
  // inside `limits`, the origin too ("<field>.origin"), maxRange NaN-free. Fields are named
  // "<field>[i].x" etc.
  static void validatePointCloud(std::span<const float> xyz, const Eigen::Vector3d& origin,
                                 const Eigen::AlignedBox3d& limits,
                                 std::string_view field = "points");
  // A box: finite, min < max on every axis, inside `limits` ("<field>.min", "<field>.max").
  static void validateBox(const Eigen::AlignedBox3d& box, const Eigen::AlignedBox3d& limits,
                          std::string_view field = "box");

  // OctoMap's streams, for snapshots: Full is the .ot stream (AbstractOcTree::write: every
  // node's log-odds, so later updates behave exactly as without the round trip), Binary the .bt
  // stream (writeBinaryConst: occupied / free only, about 1/10 of the size; later sensor updates
  // start from clamped values). deserialize throws std::runtime_error on a bad stream.
  enum class Format { Full, Binary };
  std::string serialize(Format format = Format::Full) const;
  static std::unique_ptr<OccupancyMap> deserialize(std::string_view bytes);
  // Adds a recorded map: every occupied voxel of `other` becomes occupied here (any resolution).
  OccupancyChange addOccupied(const OccupancyMap& other);
  // Reads a recorded map into this one: an OctoMap file (.bt, .ot: addOccupied) or a point
  // cloud in the text format below (.xyz, .txt, .pts). Throws OccupancyInputError with
  // "file:line:column" as the field for a bad line, std::runtime_error for an unreadable file.
  //   # comments and blank lines are skipped
  //   origin 0.0 0.0 1.2     the sensor origin of the points that follow (ray casting)
  //   1.25 -0.40 0.75        a point x y z (m); before any origin line: set occupied, no rays
  // Every coordinate must be finite and inside `limits`.
  OccupancyChange addFile(const std::filesystem::path& file, const Eigen::AlignedBox3d& limits);
  // Replaces this map's contents with a deserialized one (the version is bumped; what the
  // collision world shares stays the same object).
  void assign(std::string_view bytes);

  // False for free and unknown space.
  bool isOccupied(const Eigen::Vector3d& p) const;

  struct Voxel {
    Eigen::Vector3d center;
    double size;
  };
  std::vector<Voxel> occupiedVoxels() const;
  // The occupied set at the finest resolution (pruned leaves expanded), as OctoMap keys sorted:
  // what two maps agree on when they hold the same obstacles, whatever their tree structure.
  using Key = std::array<uint16_t, 3>;
  std::vector<Key> occupiedKeys() const;
  Eigen::Vector3d keyCenter(const Key& key) const;
  // The occupied leaves that meet the box (at most `limit`).
  std::vector<Voxel> occupiedIn(const Eigen::AlignedBox3d& box, size_t limit = 64) const;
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
