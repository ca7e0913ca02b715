# beliefs_bench: belief-aware planning time on the cube-stacking scenarios (examples/beliefs/
# cubes.hatp, embedded at configure time) of growing size; prints a table.
set(CUBES_HATP ${PROJECT_SOURCE_DIR}/examples/beliefs/cubes.hatp)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CUBES_HATP})
file(READ ${CUBES_HATP} HATP_CUBES_DOMAIN)
configure_file(cubes_domain.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/cubes_domain.hpp @ONLY)

add_executable(beliefs_bench beliefs_bench.cpp)
target_include_directories(beliefs_bench PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(beliefs_bench PRIVATE hatp_beliefs CLI11::CLI11)

# Smoke test: the sizes the issue names, each planned once; fails if a plan is missing or wrong.
add_test(NAME beliefs_bench_quick COMMAND beliefs_bench --quick)
set_tests_properties(beliefs_bench_quick PROPERTIES TIMEOUT 60)
