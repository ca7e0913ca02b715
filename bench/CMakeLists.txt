# hatp_bench: generated DWR and clean-table problems of growing size; time to the first and to
# the least-cost plan, nodes per second and peak memory. `scripts/setup.sh bench` runs it.
add_executable(hatp_bench hatp_bench.cpp generators.cpp)
# hatp_examples (examples/) embeds the example domains: the generated problems use them as is.
target_link_libraries(hatp_bench PRIVATE hatp_planner hatp_examples CLI11::CLI11)
add_dependencies(hatp_bench hatp_embedded)

# Smoke test: small sizes only, a few seconds.
add_test(NAME bench_quick COMMAND hatp_bench --quick)
set_tests_properties(bench_quick PROPERTIES TIMEOUT 60)
