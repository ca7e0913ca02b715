#include "hatp/gtp/occupancy.hpp"

#include <octomap/OcTree.h>
#include <octomap/octomap.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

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

// Collects the voxels whose occupancy flips during an update, grouped by 8x8x8 blocks.
class ChangeCollector {
 public:
  explicit ChangeCollector(const octomap::OcTree& tree) : tree_(tree) {}
  void add(const octomap::OcTreeKey& k, bool nowOccupied) {
    auto& blocks = nowOccupied ? occupied_ : freed_;
    const uint64_t block = (uint64_t(k[0] >> 3) << 32) | (uint64_t(k[1] >> 3) << 16) | (k[2] >> 3);
    auto [it, fresh] = blocks.try_emplace(block, Range{k, k});
    if (!fresh)
      for (int i = 0; i < 3; ++i) {
        it->second.lo[i] = std::min(it->second.lo[i], k[i]);
        it->second.hi[i] = std::max(it->second.hi[i], k[i]);
      }
    ++(nowOccupied ? change_.occupiedVoxels : change_.freedVoxels);
  }
  OccupancyChange finish() {
    auto boxes = [&](const std::unordered_map<uint64_t, Range>& blocks) {
      std::vector<Eigen::AlignedBox3d> out;
      out.reserve(blocks.size());
      const double h = tree_.getResolution() / 2;
      for (const auto& [b, r] : blocks) {
        octomap::point3d lo = tree_.keyToCoord(r.lo), hi = tree_.keyToCoord(r.hi);
        out.emplace_back(Eigen::Vector3d(lo.x() - h, lo.y() - h, lo.z() - h),
                         Eigen::Vector3d(hi.x() + h, hi.y() + h, hi.z() + h));
      }
      // A stable order (the maps' is not).
      std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
        return std::lexicographical_compare(a.min().data(), a.min().data() + 3, b.min().data(),
                                            b.min().data() + 3);
      });
      return out;
    };
    change_.occupied = boxes(occupied_);
    change_.freed = boxes(freed_);
    return std::move(change_);
  }

 private:
  struct Range {
    octomap::OcTreeKey lo, hi;
  };
  const octomap::OcTree& tree_;
  std::unordered_map<uint64_t, Range> occupied_, freed_;
  OccupancyChange change_;
};

bool occupiedAt(const octomap::OcTree& tree, const octomap::OcTreeKey& k) {
  const octomap::OcTreeNode* n = tree.search(k);
  return n && tree.isNodeOccupied(n);
}

// Every finest-resolution key whose centre lies in the box; false when the box leaves the
// octree's range.
template <class F>
bool forKeysIn(const octomap::OcTree& tree, const Eigen::AlignedBox3d& box, F&& f) {
  octomap::OcTreeKey lo, hi;
  if (!tree.coordToKeyChecked(pt(box.min()), lo) || !tree.coordToKeyChecked(pt(box.max()), hi))
    return false;
  for (unsigned x = lo[0]; x <= hi[0]; ++x)
    for (unsigned y = lo[1]; y <= hi[1]; ++y)
      for (unsigned z = lo[2]; z <= hi[2]; ++z) {
        octomap::OcTreeKey k(x, y, z);
        octomap::point3d c = tree.keyToCoord(k);
        if (box.contains(Eigen::Vector3d(c.x(), c.y(), c.z()))) f(k);
      }
  return true;
}

constexpr char kBase64[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

std::string str(std::string_view v) {
  return std::string(v);
}
}  // namespace

Eigen::AlignedBox3d OccupancyChange::bounds() const {
  Eigen::AlignedBox3d b;
  for (const auto& x : occupied) b.extend(x);
  for (const auto& x : freed) b.extend(x);
  return b;
}

void OccupancyChange::merge(const OccupancyChange& o) {
  occupied.insert(occupied.end(), o.occupied.begin(), o.occupied.end());
  freed.insert(freed.end(), o.freed.begin(), o.freed.end());
  occupiedVoxels += o.occupiedVoxels;
  freedVoxels += o.freedVoxels;
}

std::vector<float> decodePointsBase64(std::string_view text, std::string_view field) {
  static const auto table = [] {
    std::array<int8_t, 256> t;
    t.fill(-1);
    for (int i = 0; i < 64; ++i) t[uint8_t(kBase64[i])] = int8_t(i);
    return t;
  }();
  // Padding only at the end; no whitespace (a JSON string holds it on one line).
  size_t n = text.size();
  if (n == 0) throw OccupancyInputError(str(field), "no points (empty data)");
  size_t pad = 0;
  while (n > 0 && text[n - 1] == '=' && pad < 2) {
    --n;
    ++pad;
  }
  if ((n + pad) % 4 != 0)
    throw OccupancyInputError(str(field), "base64 text of " + std::to_string(text.size()) +
                                              " characters is not a multiple of 4");
  std::vector<uint8_t> bytes;
  bytes.reserve(n * 3 / 4);
  uint32_t acc = 0;
  int bits = 0;
  for (size_t i = 0; i < n; ++i) {
    const int8_t v = table[uint8_t(text[i])];
    if (v < 0)
      throw OccupancyInputError(str(field), "character " + std::to_string(i) + " is not base64");
    acc = (acc << 6) | uint32_t(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      bytes.push_back(uint8_t(acc >> bits));
    }
  }
  if (bytes.size() % 12 != 0)
    throw OccupancyInputError(str(field), std::to_string(bytes.size()) +
                                              " bytes: expected 12 per point (float32 x, y, z)");
  std::vector<float> out(bytes.size() / 4);
  for (size_t i = 0; i < out.size(); ++i) {
    const uint32_t u = uint32_t(bytes[4 * i]) | uint32_t(bytes[4 * i + 1]) << 8 |
                       uint32_t(bytes[4 * i + 2]) << 16 | uint32_t(bytes[4 * i + 3]) << 24;
    std::memcpy(&out[i], &u, 4);
  }
  return out;
}

std::string encodePointsBase64(std::span<const float> xyz) {
  std::string out;
  out.reserve((xyz.size() * 4 + 2) / 3 * 4);
  uint32_t acc = 0;
  int bits = 0;
  for (float f : xyz) {
    uint32_t u;
    std::memcpy(&u, &f, 4);
    for (int b = 0; b < 4; ++b) {
      acc = (acc << 8) | ((u >> (8 * b)) & 0xFF);
      bits += 8;
      while (bits >= 6) {
        bits -= 6;
        out.push_back(kBase64[(acc >> bits) & 63]);
      }
    }
  }
  if (bits > 0) out.push_back(kBase64[(acc << (6 - bits)) & 63]);
  while (out.size() % 4) out.push_back('=');
  return out;
}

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

OccupancyChange OccupancyMap::setBox(const Eigen::AlignedBox3d& box, bool occupied) {
  if (box.isEmpty()) return {};
  const float value = occupied ? tree_->getClampingThresMaxLog() : tree_->getClampingThresMinLog();
  ChangeCollector changes(*tree_);
  const bool inRange = forKeysIn(*tree_, box, [&](const octomap::OcTreeKey& k) {
    if (occupiedAt(*tree_, k) != occupied) changes.add(k, occupied);
    tree_->setNodeValue(k, value, /*lazy_eval=*/true);
  });
  if (!inRange) throw std::runtime_error("occupancy box outside the octree's range");
  tree_->updateInnerOccupancy();
  tree_->prune();
  ++version_;
  return changes.finish();
}

OccupancyChange OccupancyMap::clearBox(const Eigen::AlignedBox3d& box) {
  if (box.isEmpty()) return {};
  ChangeCollector changes(*tree_);
  // OctoMap 1.9's deleteNode asserts when a node loses its last child, so known voxels are not
  // deleted: they get a log-odds just below the occupancy threshold, which queries read as not
  // occupied and which one hit makes occupied again, as for unknown space.
  const float forgotten = tree_->getOccupancyThresLog() - 1e-3f;
  const bool inRange = forKeysIn(*tree_, box, [&](const octomap::OcTreeKey& k) {
    const octomap::OcTreeNode* n = tree_->search(k);
    if (!n) return;
    if (tree_->isNodeOccupied(n)) changes.add(k, false);
    tree_->setNodeValue(k, forgotten, /*lazy_eval=*/true);
  });
  if (!inRange) throw std::runtime_error("occupancy box outside the octree's range");
  tree_->updateInnerOccupancy();
  tree_->prune();
  ++version_;
  return changes.finish();
}

OccupancyChange OccupancyMap::insertPointCloud(std::span<const Eigen::Vector3d> points,
                                               const Eigen::Vector3d& origin, double maxRange) {
  std::vector<float> xyz;
  xyz.reserve(points.size() * 3);
  for (const auto& p : points) xyz.insert(xyz.end(), {float(p.x()), float(p.y()), float(p.z())});
  return insertPointCloud(std::span<const float>(xyz), origin, maxRange);
}

OccupancyChange OccupancyMap::insertPointCloud(std::span<const float> xyz,
                                               const Eigen::Vector3d& origin, double maxRange) {
  if (xyz.size() % 3 != 0)
    throw OccupancyInputError(
        "points", std::to_string(xyz.size()) + " coordinates: expected x, y, z per point");
  octomap::Pointcloud cloud;
  cloud.reserve(xyz.size() / 3);
  for (size_t i = 0; i + 2 < xyz.size(); i += 3) cloud.push_back(xyz[i], xyz[i + 1], xyz[i + 2]);
  // OctoMap's insertPointCloud(discretize) is computeDiscreteUpdate then updateNode per key;
  // done here in two halves to see which voxels flip.
  octomap::KeySet freeCells, occupiedCells;
  tree_->computeDiscreteUpdate(cloud, pt(origin), freeCells, occupiedCells, maxRange);
  ChangeCollector changes(*tree_);
  auto update = [&](const octomap::OcTreeKey& k, bool hit) {
    const bool before = occupiedAt(*tree_, k);
    const octomap::OcTreeNode* n = tree_->updateNode(k, hit, /*lazy_eval=*/true);
    const bool after = n && tree_->isNodeOccupied(n);
    if (before != after) changes.add(k, after);
  };
  for (const auto& k : freeCells) update(k, false);
  for (const auto& k : occupiedCells) update(k, true);
  tree_->updateInnerOccupancy();
  tree_->prune();
  ++version_;
  return changes.finish();
}

void OccupancyMap::validatePointCloud(std::span<const float> xyz, const Eigen::Vector3d& origin,
                                      const Eigen::AlignedBox3d& limits, std::string_view field) {
  const std::string f(field);
  if (xyz.empty()) throw OccupancyInputError(f, "no points");
  if (xyz.size() % 3 != 0)
    throw OccupancyInputError(
        f, std::to_string(xyz.size()) + " coordinates: expected x, y, z per point");
  auto box = [&] {
    std::ostringstream s;
    s << "[" << limits.min().x() << ", " << limits.max().x() << "] x [" << limits.min().y() << ", "
      << limits.max().y() << "] x [" << limits.min().z() << ", " << limits.max().z() << "]";
    return s.str();
  };
  for (int a = 0; a < 3; ++a)
    if (!std::isfinite(origin[a])) throw OccupancyInputError(f + ".origin", "not a finite number");
  if (!limits.contains(origin))
    throw OccupancyInputError(f + ".origin", "outside the map's limits " + box());
  static const char* axis[3] = {"x", "y", "z"};
  const float lo[3] = {float(limits.min().x()), float(limits.min().y()), float(limits.min().z())};
  const float hi[3] = {float(limits.max().x()), float(limits.max().y()), float(limits.max().z())};
  for (size_t i = 0; i < xyz.size(); ++i) {
    const float v = xyz[i];
    const int a = int(i % 3);
    if (!(v >= lo[a] && v <= hi[a])) {  // NaN fails both
      const std::string where = f + "[" + std::to_string(i / 3) + "]." + axis[a];
      if (!std::isfinite(v)) throw OccupancyInputError(where, "not a finite number");
      throw OccupancyInputError(where, std::to_string(v) + " outside the map's limits " + box());
    }
  }
}

void OccupancyMap::validateBox(const Eigen::AlignedBox3d& b, const Eigen::AlignedBox3d& limits,
                               std::string_view field) {
  const std::string f(field);
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(b.min()[a])) throw OccupancyInputError(f + ".min", "not finite");
    if (!std::isfinite(b.max()[a])) throw OccupancyInputError(f + ".max", "not finite");
  }
  for (int a = 0; a < 3; ++a)
    if (!(b.min()[a] < b.max()[a]))
      throw OccupancyInputError(f + ".max", "each 'max' must be greater than 'min'");
  if (!limits.contains(b.min())) throw OccupancyInputError(f + ".min", "outside the map's limits");
  if (!limits.contains(b.max())) throw OccupancyInputError(f + ".max", "outside the map's limits");
}

std::string OccupancyMap::serialize(Format format) const {
  std::ostringstream out(std::ios::binary);
  const bool ok = format == Format::Full ? tree_->write(out) : tree_->writeBinaryConst(out);
  if (!ok) throw std::runtime_error("cannot serialize the octree");
  return std::move(out).str();
}

std::unique_ptr<OccupancyMap> OccupancyMap::deserialize(std::string_view bytes) {
  std::istringstream in(std::string(bytes), std::ios::binary);
  // The two streams start with their own header lines.
  if (bytes.starts_with("# Octomap OcTree binary file")) {
    auto tree = std::make_unique<octomap::OcTree>(0.1);
    if (!tree->readBinary(in)) throw std::runtime_error("bad octomap binary stream");
    return std::unique_ptr<OccupancyMap>(new OccupancyMap(std::move(tree)));
  }
  if (!bytes.starts_with("# Octomap OcTree file"))
    throw std::runtime_error("not an octomap stream (no OctoMap header)");
  std::unique_ptr<octomap::AbstractOcTree> any(octomap::AbstractOcTree::read(in));
  auto* tree = dynamic_cast<octomap::OcTree*>(any.get());
  if (!tree) throw std::runtime_error("bad octomap stream (or not an OcTree)");
  any.release();
  return std::unique_ptr<OccupancyMap>(new OccupancyMap(std::unique_ptr<octomap::OcTree>(tree)));
}

OccupancyChange OccupancyMap::addOccupied(const OccupancyMap& other) {
  OccupancyChange all;
  for (const auto& v : other.occupiedVoxels()) {
    const Eigen::Vector3d h = Eigen::Vector3d::Constant(v.size / 2);
    all.merge(setBox(Eigen::AlignedBox3d(v.center - h, v.center + h), true));
  }
  return all;
}

OccupancyChange OccupancyMap::addFile(const std::filesystem::path& file,
                                      const Eigen::AlignedBox3d& limits) {
  const std::string ext = file.extension().string();
  if (ext == ".bt" || ext == ".ot") return addOccupied(*load(file));
  std::ifstream in(file);
  if (!in) throw std::runtime_error("cannot read point cloud file '" + file.string() + "'");
  OccupancyChange all;
  std::vector<float> batch;
  std::optional<Eigen::Vector3d> origin;
  auto flush = [&] {
    if (batch.empty()) return;
    if (origin) {
      all.merge(insertPointCloud(std::span<const float>(batch), *origin));
    } else {
      for (size_t i = 0; i + 2 < batch.size(); i += 3) {
        const Eigen::Vector3d p(batch[i], batch[i + 1], batch[i + 2]);
        const bool was = isOccupied(p);
        setVoxel(p, true);
        if (!was) {
          OccupancyChange one;
          const double h = resolution() / 2;
          one.occupied.emplace_back(p - Eigen::Vector3d::Constant(h),
                                    p + Eigen::Vector3d::Constant(h));
          one.occupiedVoxels = 1;
          all.merge(one);
        }
      }
    }
    batch.clear();
  };
  std::string line;
  for (size_t n = 1; std::getline(in, line); ++n) {
    const std::string where = file.string() + ":" + std::to_string(n);
    size_t pos = line.find_first_not_of(" \t\r");
    if (pos == std::string::npos || line[pos] == '#') continue;
    const bool isOrigin = line.compare(pos, 6, "origin") == 0;
    if (isOrigin) pos += 6;
    double v[3];
    for (int k = 0; k < 3; ++k) {
      const size_t start = line.find_first_not_of(" \t\r", pos);
      const std::string col =
          where + ":" + std::to_string((start == std::string::npos ? line.size() : start) + 1);
      if (start == std::string::npos)
        throw OccupancyInputError(col,
                                  std::string("expected ") + (isOrigin ? "origin x y z" : "x y z"));
      char* end = nullptr;
      v[k] = std::strtod(line.c_str() + start, &end);
      if (end == line.c_str() + start) throw OccupancyInputError(col, "expected a number");
      if (!std::isfinite(v[k])) throw OccupancyInputError(col, "not a finite number");
      if (v[k] < limits.min()[k] || v[k] > limits.max()[k])
        throw OccupancyInputError(col, "outside the map's limits");
      pos = size_t(end - line.c_str());
    }
    const size_t rest = line.find_first_not_of(" \t\r", pos);
    if (rest != std::string::npos && line[rest] != '#')
      throw OccupancyInputError(where + ":" + std::to_string(rest + 1),
                                "unexpected text after x y z");
    if (isOrigin) {
      flush();
      origin = Eigen::Vector3d(v[0], v[1], v[2]);
    } else {
      batch.insert(batch.end(), {float(v[0]), float(v[1]), float(v[2])});
    }
  }
  flush();
  return all;
}

void OccupancyMap::assign(std::string_view bytes) {
  tree_ = std::move(deserialize(bytes)->tree_);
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

std::vector<OccupancyMap::Key> OccupancyMap::occupiedKeys() const {
  std::vector<Key> out;
  const unsigned depth = tree_->getTreeDepth();
  for (auto it = tree_->begin_leafs(), end = tree_->end_leafs(); it != end; ++it) {
    if (!tree_->isNodeOccupied(*it)) continue;
    const octomap::OcTreeKey k = it.getIndexKey();  // the leaf's lowest corner key
    const unsigned span = 1u << (depth - it.getDepth());
    for (unsigned x = 0; x < span; ++x)
      for (unsigned y = 0; y < span; ++y)
        for (unsigned z = 0; z < span; ++z)
          out.push_back({uint16_t(k[0] + x), uint16_t(k[1] + y), uint16_t(k[2] + z)});
  }
  std::sort(out.begin(), out.end());
  return out;
}

Eigen::Vector3d OccupancyMap::keyCenter(const Key& key) const {
  octomap::point3d c = tree_->keyToCoord(octomap::OcTreeKey(key[0], key[1], key[2]));
  return Eigen::Vector3d(c.x(), c.y(), c.z());
}

std::vector<OccupancyMap::Voxel> OccupancyMap::occupiedIn(const Eigen::AlignedBox3d& box,
                                                          size_t limit) const {
  std::vector<Voxel> out;
  if (box.isEmpty() || tree_->size() == 0) return out;
  octomap::OcTreeKey lo, hi;
  if (!tree_->coordToKeyChecked(pt(box.min()), lo)) lo = octomap::OcTreeKey(0, 0, 0);
  if (!tree_->coordToKeyChecked(pt(box.max()), hi)) hi = octomap::OcTreeKey(65535, 65535, 65535);
  for (auto it = tree_->begin_leafs_bbx(lo, hi), end = tree_->end_leafs_bbx();
       it != end && out.size() < limit; ++it) {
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
