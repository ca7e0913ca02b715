find_package(Python3 REQUIRED COMPONENTS Interpreter)

# A real PostgreSQL server for the tests that need one (pg_server.py: Debian's initdb and
# pg_ctl on a temporary directory and a free port), started once per ctest run by the fixture
# hatp_pg; without the binaries the tests skip, saying why.
set(HATP_PG_STATE ${CMAKE_CURRENT_BINARY_DIR}/pg-state)
add_test(NAME pg_server_start
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/pg_server.py start ${HATP_PG_STATE})
add_test(NAME pg_server_stop
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/pg_server.py stop ${HATP_PG_STATE})
set_tests_properties(pg_server_start PROPERTIES FIXTURES_SETUP hatp_pg)
set_tests_properties(pg_server_stop PROPERTIES FIXTURES_CLEANUP hatp_pg)

add_executable(server_tests store_test.cpp cluster_test.cpp json_body_test.cpp event_log_test.cpp
                            session_geometry_test.cpp validation_test.cpp)
target_link_libraries(server_tests PRIVATE hatp_server hatp_gtp SQLite::SQLite3
                                           PostgreSQL::PostgreSQL GTest::gtest_main)
target_compile_definitions(server_tests PRIVATE HATP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  HATP_PG_SERVER_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/pg_server.py")
gtest_discover_tests(server_tests DISCOVERY_TIMEOUT 60 TEST_PREFIX "server."
                     PROPERTIES FIXTURES_REQUIRED hatp_pg
                                ENVIRONMENT HATP_TEST_PG_STATE=${HATP_PG_STATE})

add_test(NAME server_integration
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/integration_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_integration PROPERTIES TIMEOUT 300)
# The same suite with every hatpd on the PostgreSQL store (a database each, on the fixture's
# server): the store tests run on both implementations, and so does the service above them.
add_test(NAME server_integration_postgres
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/integration_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_integration_postgres PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77
                     FIXTURES_REQUIRED hatp_pg
                     ENVIRONMENT "HATP_TEST_STORE=postgres;HATP_TEST_PG_STATE=${HATP_PG_STATE}")
# Sessions with a scene: the GTP through the server (examples/library, examples/geonav).
add_test(NAME server_geometry
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/geometry_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_geometry PROPERTIES TIMEOUT 300)
# Occupancy updates (issue 19): clouds, boxes, errors naming the field, kill -9 between clouds.
add_test(NAME server_occupancy
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/occupancy_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_occupancy PROPERTIES TIMEOUT 300)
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

# Session snapshots and retention (issue 16, defect 12): a restart from a snapshot and the
# journal's tail rebuilds the same session; pruning and --archive.
add_test(NAME server_snapshots
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/snapshot_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_snapshots PROPERTIES TIMEOUT 120)

# Crash cycles (issue 16): writers post numbered updates, plan jobs and domains while hatpd is
# killed with SIGKILL, 24 times, across snapshots; nothing acknowledged is lost or applied twice.
add_test(NAME server_crash_cycles
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/crash_cycle_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_crash_cycles PROPERTIES TIMEOUT 180)

# hatpd on the PostgreSQL store (issue 20): a real PostgreSQL server started by the test; the
# flow through kill -9 and restart, and writers through kill -9 cycles.
add_test(NAME server_postgres_store
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/postgres_store_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_postgres_store PROPERTIES TIMEOUT 300)

# Three hatpd nodes on one PostgreSQL database (issue 20): leases, redirects, /v1/cluster,
# unique ids, failover after kill -9.
add_test(NAME server_cluster
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cluster_test.py $<TARGET_FILE:hatpd>)
set_tests_properties(server_cluster PROPERTIES TIMEOUT 300)
