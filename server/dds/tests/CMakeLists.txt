# End-to-end tests over Cyclone DDS on loopback: hatpd --dds and simulated agents (hatp-dds
# agent) in separate processes. One CTest test per case; each case has its own DDS domain id
# (dds_test.py, DOMAINS) and a random partition.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
if(HATP_BUILD_DDS)
foreach(case team_executes_dwr failed_action_replans world_update_breaks_plan late_joining_agent
        restart_resumes bad_samples_rejected execute_over_http_only cleantable_team
        running_action_carried carried_action_fails restart_running_not_redispatched
        break_and_repair_together update_answered_by_hatpd sockets_loopback_only
        security_authenticates)
  add_test(NAME dds_${case}
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/dds_test.py
                   $<TARGET_FILE:hatpd> $<TARGET_FILE:hatp-dds> DdsTest.test_${case})
  set_tests_properties(dds_${case} PROPERTIES TIMEOUT 90 LABELS dds)
endforeach()
endif()

add_executable(executor_tests executor_test.cpp)
target_link_libraries(executor_tests PRIVATE hatp_exec GTest::gtest_main)
gtest_discover_tests(executor_tests DISCOVERY_TIMEOUT 60 TEST_PREFIX "server.")

add_executable(group_commit_tests group_commit_test.cpp)
target_link_libraries(group_commit_tests PRIVATE hatp_server GTest::gtest_main)
gtest_discover_tests(group_commit_tests DISCOVERY_TIMEOUT 60 TEST_PREFIX "server.")

# Received samples decoded as hatpd does, with the fuzz target's reading of the CDR
# (fuzz/targets/dds_decode.hpp); reproducers in samples/.
add_executable(sample_decode_tests sample_decode_test.cpp)
target_link_libraries(sample_decode_tests PRIVATE hatp_dds_common hatp_server GTest::gtest_main)
target_include_directories(sample_decode_tests PRIVATE ${PROJECT_SOURCE_DIR}/fuzz/targets)
target_compile_definitions(sample_decode_tests PRIVATE HATP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(sample_decode_tests DISCOVERY_TIMEOUT 60 TEST_PREFIX "server.")
