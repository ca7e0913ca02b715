# gtp_bench: the geometric task planner (gtp/): per task success rate and median/p90 time,
# whole-plan geometric validation of the scenarios, strategies 1 vs 2, cached queries and a
# 7-DOF RRTConnect in clutter. `gtp_bench --quick` is the smoke test.
add_executable(gtp_bench gtp_bench.cpp)
target_link_libraries(gtp_bench PRIVATE hatp_gtp_planner)
target_include_directories(gtp_bench PRIVATE ${PROJECT_SOURCE_DIR}/bench)
target_compile_definitions(gtp_bench PRIVATE HATP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_test(NAME gtp_bench_quick COMMAND gtp_bench --quick)
set_tests_properties(gtp_bench_quick PROPERTIES TIMEOUT 180)
