#pragma once
// The scene description: what the symbolic entities are geometrically. Read from JSON (schema:
// schemas/scene.schema.json); errors name the JSON pointer of the offending value.
#include <Eigen/Geometry>
#include <filesystem>
#include <map>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "hatp/gtp/geometry.hpp"

namespace hatp::gtp {

// A scene error: `path()` is a JSON pointer ("/agents/0/base/theta"), what() reads
// "scene: /agents/0/base/theta: expected a number".
class SceneError : public std::runtime_error {
 public:
  SceneError(std::string path, const std::string& message);
  const std::string& path() const { return path_; }
  const std::string& message() const { return message_; }

 private:
  std::string path_;
  std::string message_;
};

struct EndEffectorDesc {
  std::string name;
  std::string link;      // the tip link
  std::string baseLink;  // where the chain starts; empty: the model's root
  Eigen::Isometry3d tool = Eigen::Isometry3d::Identity();  // tip link -> tool point
  // Widest object the hand closes on (m), across the tool frame's y axis; the hand approaches
  // along the tool's +x axis.
  double maxOpening = 0.09;
};

struct EyeDesc {
  std::string link;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // in the link's frame
};

struct AgentDesc {
  std::string name;
  std::string kind = "robot";  // "robot" or "human"
  std::string urdfText;        // the URDF document
  std::string urdfSource;      // the file it came from, or "<inline>"
  Pose2 base;
  std::map<std::string, double> joints;            // initial values; others 0 (clamped)
  std::map<std::string, double> navigationJoints;  // posture while navigating (arm tucked)
  std::vector<EndEffectorDesc> endEffectors;
  std::optional<EyeDesc> eye;
  std::vector<std::pair<std::string, std::string>> disabledCollisions;  // link pairs
  double padding = 0;                                                   // added to link shapes
  std::string jsonPath;                                                 // "/agents/3"
};

// A movable object or a piece of furniture.
struct BodyDesc {
  std::string name;
  Shape shape;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  std::string jsonPath;
};

struct LocationDesc {
  std::string name;
  std::optional<Pose2> pose;  // a base pose...
  // ...or a region of the floor (world frame), with an optional heading.
  Eigen::Vector2d regionMin = Eigen::Vector2d::Zero();
  Eigen::Vector2d regionMax = Eigen::Vector2d::Zero();
  std::optional<double> theta;
  std::string jsonPath;
};

// Where objects can be placed: a rectangle on the top face of a box piece of furniture.
struct SupportDesc {
  std::string name;
  std::string furniture;
  // In the furniture's frame; unset: the whole top shrunk by `margin`.
  std::optional<Eigen::Vector2d> regionMin, regionMax;
  double margin = 0.02;
  std::string jsonPath;
};

struct OccupancyDesc {
  std::string file;  // .bt or .ot, resolved
  double resolution = 0.05;
  std::vector<Eigen::AlignedBox3d> boxes;  // filled as occupied
  std::vector<Eigen::Vector3d> points;     // voxels containing these points are occupied
  bool empty() const { return file.empty() && boxes.empty() && points.empty(); }
};

struct SceneDesc {
  std::string name;
  std::optional<Eigen::AlignedBox2d> bounds;  // the floor area for navigation
  std::vector<AgentDesc> agents;
  std::vector<BodyDesc> furniture;
  std::vector<BodyDesc> objects;
  std::vector<LocationDesc> locations;
  std::vector<SupportDesc> supports;
  OccupancyDesc occupancy;
};

struct SceneLoadOptions {
  // Relative file names (URDF, octomap) are looked up in baseDir, then in modelPaths, then in
  // the directory given by $HATP_GTP_MODEL_PATH, then in the repository's gtp/models.
  std::filesystem::path baseDir = ".";
  std::vector<std::filesystem::path> modelPaths;
};

// Structural checks only (types, required fields, unknown fields, duplicate names, references
// between entries). Model-dependent checks (joint and link names) are done when the world is
// built, with the same kind of error.
SceneDesc parseScene(const nlohmann::json& scene, const SceneLoadOptions& options = {});
SceneDesc parseSceneText(const std::string& text, const SceneLoadOptions& options = {});
// baseDir defaults to the file's directory.
SceneDesc loadSceneFile(const std::filesystem::path& file, SceneLoadOptions options = {});

// Finds a file as SceneLoadOptions describes; throws SceneError(jsonPath) when absent.
std::filesystem::path resolveSceneFile(const std::string& name, const SceneLoadOptions& options,
                                       const std::string& jsonPath);

}  // namespace hatp::gtp
