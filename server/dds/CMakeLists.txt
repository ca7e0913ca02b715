# Execution over DDS: the executor (dispatches a session's plan to its agents; no DDS in it),
# the Cyclone DDS bridge of hatpd, the hatp-dds command-line tool, and their tests.
# Cyclone DDS 0.10 has only a C API; idlc generates C.
# enable_language(C) is in the top-level CMakeLists.txt (needed by every directory linking it).
set_property(DIRECTORY APPEND PROPERTY LABELS dds)

# Execution of plans (independent of DDS: HTTP sessions use it too, through events).
add_library(hatp_exec src/executor.cpp)
target_include_directories(hatp_exec PUBLIC include)
target_link_libraries(hatp_exec PUBLIC hatp_server)

if(NOT HATP_BUILD_DDS)
  add_subdirectory(tests)
  return()
endif()

find_package(CycloneDDS 0.10 REQUIRED)

# Types of schemas/hatp.idl. Appendable: fields can be added at the end without breaking
# older peers.
idlc_generate(TARGET hatp_dds_types FILES ${PROJECT_SOURCE_DIR}/schemas/hatp.idl
              DEFAULT_EXTENSIBILITY appendable)

# Participant (pinned to loopback), topics, QoS and sample conversions: shared by hatpd, the
# command-line tool and the benchmark.
add_library(hatp_dds_common src/dds_common.cpp)
target_include_directories(hatp_dds_common PUBLIC include)
target_link_libraries(hatp_dds_common PUBLIC hatp_dds_types CycloneDDS::ddsc
                      nlohmann_json::nlohmann_json hatp_json_body)
# DDS Security plugins (authentication, access control, cryptography): Debian ships them in
# libddsc0debian, outside the linker's path; --dds-security loads them from here.
find_path(HATP_DDS_SECURITY_PLUGIN_DIR libdds_security_auth.so
          PATHS /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/libddsc0debian /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}
                /usr/local/lib NO_DEFAULT_PATH)
if(NOT HATP_DDS_SECURITY_PLUGIN_DIR)
  set(HATP_DDS_SECURITY_PLUGIN_DIR /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/libddsc0debian)
endif()
target_compile_definitions(hatp_dds_common
                           PRIVATE HATP_DDS_SECURITY_PLUGIN_DIR="${HATP_DDS_SECURITY_PLUGIN_DIR}")

# hatpd's side: applies updates and statuses through the Service, publishes plans.
add_library(hatp_dds src/dds_bridge.cpp)
target_link_libraries(hatp_dds PUBLIC hatp_dds_common hatp_exec)

add_executable(hatp-dds tools/hatp_dds.cpp)
target_link_libraries(hatp-dds PRIVATE hatp_dds_common CLI11::CLI11)

add_subdirectory(tests)
