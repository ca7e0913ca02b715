add_executable(planner_tests
  parser_test.cpp
)
target_link_libraries(planner_tests PRIVATE hatp_planner GTest::gtest_main)
target_compile_definitions(planner_tests PRIVATE HATP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(planner_tests)
