#include "scene_geometry.hpp"

namespace hatp::cli {

std::unique_ptr<PlanningExtension> loadSceneGeometry(const SceneOptions& options,
                                                     std::string& error) {
  error = options.files.front() +
          ": this hatp was built without the geometric task planner (HATP_BUILD_GTP=OFF)";
  return nullptr;
}

}  // namespace hatp::cli
