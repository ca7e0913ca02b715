# hatp_dds_bench: latency from ActionStatus / WorldUpdate samples to the next PlanDispatch, and
# updates per second applied and persisted, against a real hatpd --dds process (loopback).
add_executable(hatp_dds_bench dds_bench.cpp)
target_link_libraries(hatp_dds_bench PRIVATE hatp_dds_common hatp_examples CLI11::CLI11)
add_dependencies(hatp_dds_bench hatp_embedded hatpd)
