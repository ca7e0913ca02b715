set_property(DIRECTORY PROPERTY LABELS server)

find_package(Boost 1.74 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)

set(SCHEMA_HEADER ${CMAKE_CURRENT_BINARY_DIR}/embedded_schemas.hpp)
file(GLOB SCHEMA_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/schemas/*.schema.json)
add_custom_command(
  OUTPUT ${SCHEMA_HEADER}
  COMMAND ${CMAKE_COMMAND} -DOUT=${SCHEMA_HEADER} -DSRC=${PROJECT_SOURCE_DIR}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_schemas.cmake
  DEPENDS ${SCHEMA_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/embed_schemas.cmake)
add_custom_target(hatp_schemas DEPENDS ${SCHEMA_HEADER})

# The web page served at / (server/web/, plus the JavaScript client as /hatp.js).
set(WEB_HEADER ${CMAKE_CURRENT_BINARY_DIR}/embedded_web.hpp)
file(GLOB WEB_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/web/*.html
     ${CMAKE_CURRENT_SOURCE_DIR}/web/*.js ${CMAKE_CURRENT_SOURCE_DIR}/web/*.css
     ${CMAKE_CURRENT_SOURCE_DIR}/web/*.svg)
add_custom_command(
  OUTPUT ${WEB_HEADER}
  COMMAND ${CMAKE_COMMAND} -DOUT=${WEB_HEADER} -DSRC=${PROJECT_SOURCE_DIR}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/web/embed_web.cmake
  DEPENDS ${WEB_FILES} ${PROJECT_SOURCE_DIR}/clients/js/src/hatp.js
          ${CMAKE_CURRENT_SOURCE_DIR}/web/embed_web.cmake)
add_custom_target(hatp_web DEPENDS ${WEB_HEADER})

# The bounded JSON reader of every request body and DDS sample (RapidJSON, nlohmann's verdict on
# the rare texts they disagree on, one depth limit on both paths).
add_library(hatp_json_body STATIC src/json_body.cpp)
target_include_directories(hatp_json_body PUBLIC include)
target_link_libraries(hatp_json_body PUBLIC nlohmann_json::nlohmann_json)

add_library(hatp_server
  src/service.cpp
  src/responses.cpp
  src/event_log.cpp
  src/world_json.cpp
  src/routes.cpp
  src/recovery.cpp
  src/domains.cpp
  src/session.cpp
  src/sessions.cpp
  src/session_updates.cpp
  src/plan_validity.cpp
  src/jobs.cpp
  src/stateless.cpp
  src/http.cpp
  src/validation.cpp
  src/sqlite_store.cpp
  src/sqlite_records.cpp
  src/memory_store.cpp
  src/session_geometry.cpp
)
add_dependencies(hatp_server hatp_schemas hatp_web)
# GCC 12's -Wrestrict false positive (std::string inlined at -O2) fires inside valijson's
# json_pointer.hpp; the code is valijson's, so the warning is silenced for that file only.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(src/validation.cpp PROPERTIES COMPILE_OPTIONS -Wno-restrict)
endif()
target_include_directories(hatp_server PUBLIC include PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(hatp_server PUBLIC hatp_json_body hatp_planner hatp_beliefs Boost::boost SQLite::SQLite3 spdlog::spdlog Threads::Threads)
# Sessions with a scene plan with the GTP (session_geometry.cpp); scene file names are looked up
# in $HATP_GTP_MODEL_PATH, then here.
target_link_libraries(hatp_server PRIVATE hatp_gtp_planner)
target_compile_definitions(hatp_server PRIVATE
  HATP_SERVER_GTP_MODELS="${PROJECT_SOURCE_DIR}/gtp/models")

# Execution and DDS (server/dds): the executor, the Cyclone DDS bridge, the hatp-dds tool.
add_subdirectory(dds)

add_executable(hatpd src/main.cpp)
target_link_libraries(hatpd PRIVATE hatp_server hatp_exec hatp_examples CLI11::CLI11)
if(HATP_BUILD_DDS)
  target_link_libraries(hatpd PRIVATE hatp_dds)
  target_compile_definitions(hatpd PRIVATE HATP_WITH_DDS=1)
endif()
# jemalloc: a request builds and frees many small JSON nodes; glibc's malloc spent a third of
# the server's CPU consolidating them (bench/server/README.md). Optional for other builds.
find_package(PkgConfig)
if(PkgConfig_FOUND)
  pkg_check_modules(JEMALLOC IMPORTED_TARGET jemalloc)
endif()
if(JEMALLOC_FOUND)
  target_link_libraries(hatpd PRIVATE PkgConfig::JEMALLOC)
else()
  message(WARNING "jemalloc not found (Debian package libjemalloc-dev): hatpd uses glibc malloc")
endif()
add_dependencies(hatpd hatp_embedded)

add_subdirectory(tests)
