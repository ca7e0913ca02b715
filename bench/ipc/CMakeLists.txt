# hatp_ipc_bench: every problem of the IPC 2020 total-order track (or a subset) in a child
# process with time and memory limits, plans verified; see README.md.
add_executable(hatp_ipc_bench ipc_bench.cpp)
target_link_libraries(hatp_ipc_bench PRIVATE hatp_planner CLI11::CLI11)
target_compile_definitions(hatp_ipc_bench PRIVATE HATP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
