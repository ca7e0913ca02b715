# hatp_ipc_bench: every problem of the IPC 2020 total-order track (or a subset) in a child
# process with time and memory limits, plans verified; see README.md.
add_executable(hatp_ipc_bench ipc_bench.cpp)
target_link_libraries(hatp_ipc_bench PRIVATE hatp_planner CLI11::CLI11)
target_compile_definitions(hatp_ipc_bench PRIVATE HATP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Smoke test: the first problem of three domains (one of them recursive), plans verified;
# skipped when the benchmark folder is absent.
add_test(NAME ipc_bench_quick COMMAND hatp_ipc_bench --domain Barman-BDI --domain Transport
         --domain Childsnack --problems-per-domain 1 --limit-ms 10000 --jobs 1 --require-solved)
set_tests_properties(ipc_bench_quick PROPERTIES TIMEOUT 120 SKIP_RETURN_CODE 77)

# The compile-time HDDL transformations as the benchmark's flag, passed on to its children:
# off, the same problems still solve and verify; a wrong name is refused before anything runs.
add_test(NAME ipc_bench_transforms_off COMMAND hatp_ipc_bench --domain Transport --domain Towers
         --problems-per-domain 2 --limit-ms 10000 --jobs 1 --transform none --require-solved)
set_tests_properties(ipc_bench_transforms_off PROPERTIES TIMEOUT 120 SKIP_RETURN_CODE 77)
add_test(NAME ipc_bench_transform_unknown COMMAND hatp_ipc_bench --transform no-pullup,pulup)
set_tests_properties(ipc_bench_transform_unknown PROPERTIES
                     PASS_REGULAR_EXPRESSION "unknown HDDL transformation 'pulup'")
