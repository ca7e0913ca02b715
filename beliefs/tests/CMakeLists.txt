# Every *_test.cpp here is part of beliefs_tests.
file(GLOB BELIEFS_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(beliefs_tests ${BELIEFS_TEST_SOURCES})
target_link_libraries(beliefs_tests PRIVATE hatp_beliefs GTest::gtest_main GTest::gmock)
target_compile_definitions(beliefs_tests PRIVATE HATP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(beliefs_tests DISCOVERY_TIMEOUT 60 TEST_PREFIX "beliefs.")

# The command line, as a user drives it (needs the hatp target of cli/).
add_test(NAME beliefs_cli COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_beliefs.sh $<TARGET_FILE:hatp> ${PROJECT_SOURCE_DIR})
