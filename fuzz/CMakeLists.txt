# libFuzzer targets (fuzz/README.md). Only configured with -DHATP_FUZZ=ON and clang; the
# libraries they link are then built with the same instrumentation (instrument.cmake).
# Build:  cmake --build build-fuzz --target hatp_fuzz
# Run:    bench/fuzz --build build-fuzz --time 60       (a table of execs, coverage, findings)
# Smoke:  ctest --test-dir build-fuzz -L fuzz            (30 s a target, fails on a finding)
set(HATP_FUZZ_SMOKE_SECONDS 30 CACHE STRING "seconds of each fuzz target's smoke test")

add_custom_target(hatp_fuzz)

function(hatp_fuzz_target name)
  cmake_parse_arguments(PARSE_ARGV 1 F "" "" "SOURCES;LIBRARIES")
  add_executable(fuzz_${name} ${F_SOURCES})
  target_link_libraries(fuzz_${name} PRIVATE ${F_LIBRARIES})
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(hatp_fuzz fuzz_${name})
  add_test(NAME fuzz.${name}
           COMMAND ${PROJECT_SOURCE_DIR}/bench/fuzz --build ${PROJECT_BINARY_DIR}
                   --time ${HATP_FUZZ_SMOKE_SECONDS} --check ${name})
  set_tests_properties(fuzz.${name} PROPERTIES LABELS fuzz
                       TIMEOUT 240)
endfunction()

hatp_fuzz_target(hatp_reader SOURCES targets/hatp_reader.cpp LIBRARIES hatp_planner)
hatp_fuzz_target(hddl_reader SOURCES targets/hddl_reader.cpp LIBRARIES hatp_planner)
hatp_fuzz_target(json_body SOURCES targets/json_body.cpp LIBRARIES hatp_json_body)

# The request validation of the server (server/src/validation.cpp and the embedded schemas
# server/ generates), without the rest of hatp_server: the fuzz build compiles only this.
find_path(HATP_FUZZ_VALIJSON_DIR valijson/validator.hpp REQUIRED)
add_library(hatp_fuzz_validation STATIC ${PROJECT_SOURCE_DIR}/server/src/validation.cpp)
add_dependencies(hatp_fuzz_validation hatp_schemas)
target_include_directories(hatp_fuzz_validation PUBLIC ${PROJECT_SOURCE_DIR}/server/include
                           PRIVATE ${PROJECT_BINARY_DIR}/server)
target_include_directories(hatp_fuzz_validation SYSTEM PRIVATE ${HATP_FUZZ_VALIJSON_DIR})
target_link_libraries(hatp_fuzz_validation PUBLIC nlohmann_json::nlohmann_json)
hatp_fuzz_target(request_validation SOURCES targets/request_validation.cpp
                 LIBRARIES hatp_fuzz_validation hatp_json_body)

# DDS: hatp-dds publish's input and samples as hatpd decodes them (server/dds/src/dds_common.cpp
# and the types idlc generates; Cyclone DDS itself is Debian's, not instrumented).
hatp_fuzz_target(dds_publish SOURCES targets/dds_publish.cpp
                 LIBRARIES hatp_dds_common hatp_fuzz_validation)
hatp_fuzz_target(dds_sample SOURCES targets/dds_sample.cpp
                 LIBRARIES hatp_dds_common hatp_fuzz_validation)

# Scene JSON: the GTP's scene loader alone (gtp/src/scene.cpp, geometry.cpp; Eigen), not the
# whole hatp_gtp (Bullet, OMPL, urdfdom): building the geometric world is not fuzzed here.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
add_library(hatp_fuzz_scene STATIC ${PROJECT_SOURCE_DIR}/gtp/src/scene.cpp
                                   ${PROJECT_SOURCE_DIR}/gtp/src/geometry.cpp)
target_include_directories(hatp_fuzz_scene PUBLIC ${PROJECT_SOURCE_DIR}/gtp/include)
target_link_libraries(hatp_fuzz_scene PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json)
hatp_fuzz_target(scene_json SOURCES targets/scene_json.cpp LIBRARIES hatp_fuzz_scene)
target_compile_definitions(fuzz_scene_json
                           PRIVATE HATP_FUZZ_GTP_MODELS="${PROJECT_SOURCE_DIR}/gtp/models")
