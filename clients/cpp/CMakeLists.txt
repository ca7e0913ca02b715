# C++ client of hatpd on the server's HTTP stack (Boost.Beast), with nlohmann::json.
find_package(Boost 1.74 REQUIRED)
find_package(Threads REQUIRED)

add_library(hatp_client src/client.cpp)
target_include_directories(hatp_client PUBLIC include)
target_link_libraries(hatp_client PUBLIC nlohmann_json::nlohmann_json Boost::boost Threads::Threads)

add_executable(hatp_client_tests tests/client_test.cpp)
target_link_libraries(hatp_client_tests PRIVATE hatp_client GTest::gtest)
target_compile_definitions(hatp_client_tests PRIVATE HATPD_PATH="$<TARGET_FILE:hatpd>"
                                                     HATP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(hatp_client_tests hatpd)
gtest_discover_tests(hatp_client_tests TEST_PREFIX cpp_client. DISCOVERY_TIMEOUT 60)
