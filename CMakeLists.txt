cmake_minimum_required(VERSION 3.25)
project(hatp VERSION 0.1.0 LANGUAGES CXX)
# C for the code idlc generates from schemas/hatp.idl (server/dds); enabled here because every
# directory whose targets link it needs the C rules.
enable_language(C)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
add_compile_options(-Wall -Wextra)

# libFuzzer targets with AddressSanitizer and UBSan (fuzz/README.md), in a build directory of
# their own: cmake -S . -B build-fuzz -DHATP_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++
#   -DCMAKE_C_COMPILER=clang. Every library the targets link is then instrumented too.
option(HATP_FUZZ "Build the libFuzzer targets of fuzz/ (clang, ASan + UBSan)" OFF)
if(HATP_FUZZ)
  include(fuzz/instrument.cmake)
endif()

enable_testing()
find_package(GTest REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
include(GoogleTest)

# One switch per module, all on by default. The planner core (planner/, beliefs/, the hatp
# command line, examples/) is always built; `scripts/setup.sh planner` builds and tests it
# alone with everything below off.
option(HATP_BUILD_GTP "the geometric task planner (gtp/: Bullet, OMPL, OctoMap, urdfdom)" ON)
option(HATP_BUILD_SERVER "hatpd and its tests (server/; needs HATP_BUILD_GTP)" ON)
option(HATP_BUILD_DDS "execution over Cyclone DDS (hatpd --dds, hatp-dds, the scenarios)" ON)
option(HATP_BUILD_CLIENTS "the official clients and their tests (clients/; needs the server)" ON)
option(HATP_BUILD_BENCH "the benchmarks and their smoke tests (bench/)" ON)
option(HATP_BUILD_BROWSER_TESTS "the web page in Chromium and the TypeScript check (node)" ON)
if(HATP_BUILD_SERVER AND NOT HATP_BUILD_GTP)
  message(FATAL_ERROR "HATP_BUILD_SERVER needs HATP_BUILD_GTP (sessions with a scene)")
endif()
foreach(needs_server HATP_BUILD_DDS HATP_BUILD_CLIENTS HATP_BUILD_BROWSER_TESTS)
  if(${needs_server} AND NOT HATP_BUILD_SERVER)
    message(STATUS "${needs_server} is off: it needs HATP_BUILD_SERVER")
    set(${needs_server} OFF)
  endif()
endforeach()

# Every test is labelled by its module (ctest -L planner); see the LABELS directory property
# in each module's CMakeLists.txt.
add_subdirectory(planner)
if(HATP_BUILD_GTP)
  add_subdirectory(gtp)
endif()
add_subdirectory(beliefs)
add_subdirectory(examples)
add_subdirectory(cli)
if(HATP_BUILD_SERVER)
  add_subdirectory(server)
endif()
if(HATP_BUILD_DDS)
  add_subdirectory(tests/scenarios)
endif()
if(HATP_BUILD_CLIENTS OR HATP_BUILD_BROWSER_TESTS)
  add_subdirectory(clients)
endif()
if(HATP_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(HATP_FUZZ)
  add_subdirectory(fuzz)
endif()
