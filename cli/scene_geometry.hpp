#pragma once
// `hatp plan --scene`: the GTP's geometric predicates on a scene and recorded maps. The CLI
// sees only the planning extension; a build without gtp/ (HATP_BUILD_GTP=OFF) links
// scene_geometry_none.cpp, which refuses the option with a message.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "hatp/planning.hpp"

namespace hatp::cli {

struct SceneOptions {
  std::vector<std::string> files;  // the scene JSON, then OctoMap files and point clouds
  int strategy = 2;
  uint32_t alternatives = 3;
};

// Null with `error` set (naming the file, and file:line:column where the input says) when the
// scene or a map cannot be read, or when this build has no GTP.
std::unique_ptr<PlanningExtension> loadSceneGeometry(const SceneOptions& options,
                                                     std::string& error);

}  // namespace hatp::cli
