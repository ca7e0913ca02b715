# hatp, the command line. Without gtp/ (HATP_BUILD_GTP=OFF) `--scene` is refused with a message.
set_property(DIRECTORY PROPERTY LABELS cli)

if(HATP_BUILD_GTP)
  add_executable(hatp hatp.cpp scene_geometry.cpp)
  target_link_libraries(hatp PRIVATE hatp_gtp_planner)
else()
  add_executable(hatp hatp.cpp scene_geometry_none.cpp)
endif()
target_link_libraries(hatp PRIVATE hatp_planner hatp_beliefs hatp_examples CLI11::CLI11)
add_dependencies(hatp hatp_embedded)

add_test(NAME cli_end_to_end COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tests/cli_test.sh $<TARGET_FILE:hatp> ${PROJECT_SOURCE_DIR})
if(NOT HATP_BUILD_GTP)
  # The planner-only build refuses a scene with a message instead of failing to link or load.
  add_test(NAME cli_scene_without_gtp
           COMMAND hatp plan ${PROJECT_SOURCE_DIR}/examples/library/library.hatp
                   --state ${PROJECT_SOURCE_DIR}/examples/library/problem.hatp --goal "X()"
                   --scene ${PROJECT_SOURCE_DIR}/examples/library/scene.json)
  set_tests_properties(cli_scene_without_gtp PROPERTIES
                       PASS_REGULAR_EXPRESSION "built without the geometric task planner")
endif()
