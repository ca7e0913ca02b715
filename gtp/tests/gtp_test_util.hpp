#pragma once
// Helpers for the GTP tests: paths, the shipped models, small scenes built in code.
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "hatp/gtp/scene.hpp"
#include "hatp/gtp/world.hpp"

namespace hatp::gtp::test {

inline std::filesystem::path gtpDir() {
  return HATP_GTP_DIR;
}

inline std::string readText(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline SceneLoadOptions options() {
  SceneLoadOptions o;
  o.baseDir = gtpDir() / "models";
  return o;
}

// The PR2-like robot with the arm tucked for navigation, as the library scene has it.
inline nlohmann::json pr2(const std::string& name, double x, double y, double theta = 0) {
  return {{"name", name},
          {"urdf", "pr2_like.urdf"},
          {"base", {{"x", x}, {"y", y}, {"theta", theta}}},
          {"joints", {{"torso_lift_joint", 0.1}}},
          {"navigation_joints",
           {{"torso_lift_joint", 0.1},
            {"r_shoulder_lift_joint", 1.3963},
            {"r_upper_arm_roll_joint", -1.5708},
            {"r_elbow_flex_joint", -2.0},
            {"r_wrist_flex_joint", -0.1}}},
          {"end_effectors",
           {{{"name", "right_hand"},
             {"link", "r_gripper_tool_frame"},
             {"base_link", "torso_lift_link"}}}},
          {"eye", {{"link", "head_tilt_link"}, {"offset", {0.1, 0, 0.03}}}}};
}

inline nlohmann::json human(const std::string& name, double x, double y, double theta = 0) {
  return {{"name", name},
          {"kind", "human"},
          {"urdf", "human.urdf"},
          {"base", {{"x", x}, {"y", y}, {"theta", theta}}},
          {"joints", {{"r_shoulder_pitch_joint", 1.45}, {"l_shoulder_pitch_joint", 1.45}}},
          {"end_effectors", {{{"name", "right_hand"}, {"link", "r_hand"}, {"base_link", "torso"}}}},
          {"eye", {{"link", "head"}, {"offset", {0.08, 0, 0.12}}}}};
}

inline nlohmann::json box(const std::string& name, double sx, double sy, double sz, double x,
                          double y, double z, double yaw = 0) {
  return {{"name", name},
          {"shape", {{"type", "box"}, {"size", {sx, sy, sz}}}},
          {"pose", {{"xyz", {x, y, z}}, {"rpy", {0, 0, yaw}}}}};
}

// A wall standing on the floor from (x0, y0) to (x1, y1), axis-aligned, 2 m high.
inline nlohmann::json wall(const std::string& name, double x0, double y0, double x1, double y1,
                           double thickness = 0.1) {
  double cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  double sx = std::max(std::abs(x1 - x0), thickness), sy = std::max(std::abs(y1 - y0), thickness);
  return box(name, sx, sy, 2.0, cx, cy, 1.0);
}

inline std::unique_ptr<GeometricWorld> makeWorld(const nlohmann::json& scene) {
  return std::make_unique<GeometricWorld>(parseScene(scene, options()));
}

}  // namespace hatp::gtp::test
