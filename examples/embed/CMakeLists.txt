# A program that plans through the library (the 40 lines to start from when embedding hatp).
add_executable(plan_dwr plan_dwr.cpp)
target_link_libraries(plan_dwr PRIVATE hatp_planner)
add_test(NAME example_embed_plan_dwr
         COMMAND plan_dwr ${PROJECT_SOURCE_DIR}/examples/dwr/dwr.hatp
                 ${PROJECT_SOURCE_DIR}/examples/dwr/problem.hatp)
# The example's optimal cost and the three agents' streams.
set_tests_properties(example_embed_plan_dwr PROPERTIES
                     PASS_REGULAR_EXPRESSION "cost 21\n.*K1: \\[.*K2: \\[.*R1: \\[")
