# hatp_gtp: the geometric task planner (scene, kinematics, collision world, occupancy map,
# navigation, visibility). Works as a subdirectory of the top-level project and standalone:
#   cmake -S gtp -B /tmp/gtp-build -DCMAKE_BUILD_TYPE=Release && cmake --build /tmp/gtp-build
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  cmake_minimum_required(VERSION 3.25)
  project(hatp_gtp VERSION 0.1.0 LANGUAGES CXX)
  set(CMAKE_CXX_STANDARD 20)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  set(CMAKE_CXX_EXTENSIONS OFF)
  set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
  if(NOT CMAKE_BUILD_TYPE)
    set(CMAKE_BUILD_TYPE RelWithDebInfo)
  endif()
  add_compile_options(-Wall -Wextra)
  enable_testing()
  find_package(GTest REQUIRED)
  find_package(nlohmann_json 3.10 REQUIRED)
  include(GoogleTest)
endif()

set_property(DIRECTORY PROPERTY LABELS gtp)

# Debian 12: libeigen3-dev libbullet-dev libompl-dev liboctomap-dev liburdfdom-dev
# libboost-serialization-dev libboost-filesystem-dev libboost-system-dev (OMPL links them).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Bullet MODULE REQUIRED)  # CMake's FindBullet: Debian's BulletConfig names a missing lib
find_package(ompl REQUIRED)           # variables only, no imported target
find_package(octomap REQUIRED)
find_package(urdfdom REQUIRED)

add_library(hatp_gtp STATIC
  src/geometry.cpp
  src/scene.cpp
  src/kinematics.cpp
  src/occupancy.cpp
  src/collision.cpp
  src/world.cpp
  src/navigation.cpp
  src/visibility.cpp
  src/planner.cpp
  src/ompl_solve.cpp
  src/motion.cpp
  src/manipulation.cpp
  src/recheck.cpp
)
target_include_directories(hatp_gtp PUBLIC include)
# SYSTEM: no -Wextra noise from the libraries' headers. None of them is in a public header
# except Eigen (and nlohmann_json).
target_include_directories(hatp_gtp SYSTEM PRIVATE ${BULLET_INCLUDE_DIRS} ${OMPL_INCLUDE_DIRS}
                                                   ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(hatp_gtp
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE ${BULLET_LIBRARIES} ${OMPL_LIBRARIES} ${OCTOMAP_LIBRARIES} urdfdom::urdfdom_model)
target_compile_definitions(hatp_gtp PRIVATE
  HATP_GTP_MODEL_DIR="${CMAKE_CURRENT_SOURCE_DIR}/models")
set_target_properties(hatp_gtp PROPERTIES POSITION_INDEPENDENT_CODE ON)

# The planner wiring (evaluable predicates, the geometric state on the planner's trail, the
# backtracking strategies, the query cache): only with the planner library of the project.
if(TARGET hatp_planner)
  add_library(hatp_gtp_planner STATIC src/planner_adapter.cpp)
  target_link_libraries(hatp_gtp_planner PUBLIC hatp_gtp hatp_planner)
  set_target_properties(hatp_gtp_planner PROPERTIES POSITION_INDEPENDENT_CODE ON)
endif()

# Median timings of the basic queries (README numbers): build/gtp/gtp_timings
add_executable(gtp_timings tools/gtp_timings.cpp)
target_link_libraries(gtp_timings PRIVATE hatp_gtp)
target_compile_definitions(gtp_timings PRIVATE HATP_GTP_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

if(BUILD_TESTING OR NOT DEFINED BUILD_TESTING)
  file(GLOB GTP_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/*_test.cpp)
  add_executable(gtp_tests ${GTP_TEST_SOURCES})
  target_link_libraries(gtp_tests PRIVATE hatp_gtp GTest::gtest_main)
  target_compile_definitions(gtp_tests PRIVATE HATP_GTP_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
  # The scene schema is checked against the example scenes when valijson is there.
  find_path(VALIJSON_INCLUDE_DIR valijson/validator.hpp)
  if(VALIJSON_INCLUDE_DIR)
    target_include_directories(gtp_tests SYSTEM PRIVATE ${VALIJSON_INCLUDE_DIR})
    target_compile_definitions(gtp_tests PRIVATE HATP_GTP_HAVE_VALIJSON=1)
  endif()
  gtest_discover_tests(gtp_tests DISCOVERY_TIMEOUT 60 TEST_PREFIX "gtp.")
  if(TARGET hatp_gtp_planner)
    # Plans through the real planner search: tests/planning/*_test.cpp.
    file(GLOB GTP_PLANNING_TEST_SOURCES CONFIGURE_DEPENDS
         ${CMAKE_CURRENT_SOURCE_DIR}/tests/planning/*_test.cpp)
    add_executable(gtp_planning_tests ${GTP_PLANNING_TEST_SOURCES})
    target_link_libraries(gtp_planning_tests PRIVATE hatp_gtp_planner GTest::gtest_main)
    target_include_directories(gtp_planning_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/tests)
    target_compile_definitions(gtp_planning_tests PRIVATE
      HATP_GTP_DIR="${CMAKE_CURRENT_SOURCE_DIR}" HATP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    gtest_discover_tests(gtp_planning_tests DISCOVERY_TIMEOUT 60 TEST_PREFIX "gtp.")
    # hatp plan --scene, as a user runs it (the hatp target is defined in cli/).
    add_test(NAME gtp.cli_scene COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tests/cli_scene_test.sh
                                        $<TARGET_FILE:hatp> ${PROJECT_SOURCE_DIR})
    set_tests_properties(gtp.cli_scene PROPERTIES TIMEOUT 120)
  endif()
endif()
