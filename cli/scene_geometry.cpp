#include "scene_geometry.hpp"

#include "hatp/gtp/planner_adapter.hpp"

namespace hatp::cli {

std::unique_ptr<PlanningExtension> loadSceneGeometry(const SceneOptions& options,
                                                     std::string& error) {
  std::unique_ptr<gtp::PlannerAdapter> geometry;
  const std::string& scene = options.files.front();
  try {
    gtp::AdapterOptions go;
    go.strategy = options.strategy;
    go.alternatives = options.alternatives;
    geometry = gtp::loadPlannerAdapter(scene, go);
  } catch (const std::exception& e) {
    error = scene + ": " + e.what();
    return nullptr;
  }
  // Recorded maps after the scene: OctoMap files and point clouds, added to its occupancy.
  gtp::GeometricWorld& world = geometry->world();
  for (size_t i = 1; i < options.files.size(); ++i) {
    try {
      world.occupancy().addFile(options.files[i], world.occupancyLimits());
    } catch (const gtp::OccupancyInputError& e) {
      error = e.what();  // names file:line:column
      return nullptr;
    } catch (const std::exception& e) {
      error = options.files[i] + ": " + e.what();
      return nullptr;
    }
  }
  return geometry;
}

}  // namespace hatp::cli
