# Every *_test.cpp here is part of planner_tests.
file(GLOB PLANNER_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(planner_tests ${PLANNER_TEST_SOURCES})
target_link_libraries(planner_tests PRIVATE hatp_planner GTest::gtest_main GTest::gmock)
target_compile_definitions(planner_tests PRIVATE HATP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                 HATP_TEST_PLUGIN="$<TARGET_FILE:hatp_test_plugin>")
add_dependencies(planner_tests hatp_test_plugin)
gtest_discover_tests(planner_tests DISCOVERY_TIMEOUT 60 TEST_PREFIX "planner.")

# A plugin shared library, loaded by the plugin tests.
add_library(hatp_test_plugin MODULE plugin/test_plugin.cpp)
target_link_libraries(hatp_test_plugin PRIVATE hatp_planner)
