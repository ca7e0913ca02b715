# Belief-aware planning: per-agent belief states, observability rules, belief-synchronisation
# actions. Plugs into the planner through ActionHook and PlanningExtension.
set_property(DIRECTORY PROPERTY LABELS beliefs)

add_library(hatp_beliefs
  src/belief_model.cpp
  src/tracker.cpp
  src/analysis.cpp
  src/extension.cpp
  src/observation_order.cpp
)
target_include_directories(hatp_beliefs PUBLIC include)
target_link_libraries(hatp_beliefs PUBLIC hatp_planner)
set_target_properties(hatp_beliefs PROPERTIES POSITION_INDEPENDENT_CODE ON)

if(BUILD_TESTING OR NOT DEFINED BUILD_TESTING)
  add_subdirectory(tests)
endif()
