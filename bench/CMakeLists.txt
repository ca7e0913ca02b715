set_property(DIRECTORY PROPERTY LABELS bench)

# hatp_bench: generated DWR and clean-table problems of growing size; time to the first and to
# the least-cost plan, nodes per second and peak memory. `scripts/setup.sh bench` runs it.
add_executable(hatp_bench hatp_bench.cpp generators.cpp)
# hatp_examples (examples/) embeds the example domains: the generated problems use them as is.
target_link_libraries(hatp_bench PRIVATE hatp_planner hatp_examples CLI11::CLI11)
add_dependencies(hatp_bench hatp_embedded)

# Smoke test: small sizes only, a few seconds.
add_test(NAME bench_quick COMMAND hatp_bench --quick)
set_tests_properties(bench_quick PROPERTIES TIMEOUT 60)

# streams_bench: the team view (streams, links, schedule) of plans of 10 to 10000 actions.
add_executable(streams_bench streams_bench.cpp generators.cpp)
target_link_libraries(streams_bench PRIVATE hatp_planner hatp_examples CLI11::CLI11)
add_dependencies(streams_bench hatp_embedded)
add_test(NAME streams_bench_quick COMMAND streams_bench --quick --repeat 1)
set_tests_properties(streams_bench_quick PROPERTIES TIMEOUT 120)

# hatp_ipc_bench: the IPC 2020 total-order track (bench/ipc/README.md).
add_subdirectory(ipc)

# beliefs_bench: belief-aware planning on the cube-stacking scenarios (bench/beliefs).
add_subdirectory(beliefs)

# hatp_dds_bench: execution over DDS against hatpd --dds (bench/dds).
if(HATP_BUILD_DDS)
  add_subdirectory(dds)
endif()

# gtp_bench: the geometric task planner (bench/gtp).
if(HATP_BUILD_GTP)
  add_subdirectory(gtp)
endif()
