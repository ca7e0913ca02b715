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

add_subdirectory(planner)
add_subdirectory(gtp)
add_subdirectory(beliefs)
add_subdirectory(examples)
add_subdirectory(cli)
add_subdirectory(server)
add_subdirectory(tests/scenarios)
add_subdirectory(clients)
add_subdirectory(bench)
if(HATP_FUZZ)
  add_subdirectory(fuzz)
endif()
