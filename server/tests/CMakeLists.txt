add_executable(server_tests store_test.cpp json_body_test.cpp event_log_test.cpp validation_test.cpp)
target_link_libraries(server_tests PRIVATE hatp_server SQLite::SQLite3 GTest::gtest_main)
target_compile_definitions(server_tests PRIVATE HATP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(server_tests DISCOVERY_TIMEOUT 60 TEST_PREFIX "server.")

find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME server_integration
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/integration_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_integration PROPERTIES TIMEOUT 300)
# Sessions with a scene: the GTP through the server (examples/library, examples/geonav).
add_test(NAME server_geometry
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/geometry_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_geometry PROPERTIES TIMEOUT 300)
add_test(NAME server_hddl_route
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/hddl_route_test.py
                 $<TARGET_FILE:hatpd> $<TARGET_FILE:hatp>)
set_tests_properties(server_hddl_route PROPERTIES TIMEOUT 120)
# The HTTP front end under abuse (issue 16): descriptor exhaustion, Last-Event-ID values,
# slowloris, 1,000 connections, pipelining, 100 MB bodies.
add_test(NAME server_abuse
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/abuse_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_abuse PROPERTIES TIMEOUT 180)

# Throughput of the update journal (a benchmark, not a test).
add_executable(store_bench store_bench.cpp)
target_link_libraries(store_bench PRIVATE hatp_server)

# Hostile request bodies (issue 16): deep nesting, NUL bytes, megabytes of brackets.
add_test(NAME server_hostile_input
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/hostile_input_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_hostile_input PROPERTIES TIMEOUT 300)

# The live session loop (issue 18): plans checked with the planner's semantics, no runaway
# replanning.
add_test(NAME server_live_loop
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/live_loop_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_live_loop PROPERTIES TIMEOUT 300)
