add_executable(hatp hatp.cpp)
target_link_libraries(hatp PRIVATE hatp_planner hatp_beliefs hatp_gtp_planner hatp_examples CLI11::CLI11)
add_dependencies(hatp hatp_embedded)

add_test(NAME cli_end_to_end COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tests/cli_test.sh $<TARGET_FILE:hatp> ${PROJECT_SOURCE_DIR})
