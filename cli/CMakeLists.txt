# The examples are embedded so `hatp demo` (and the server later) need no files at run time.
set(EMBED_HEADER ${CMAKE_CURRENT_BINARY_DIR}/embedded_examples.hpp)
set(EMBED_INPUTS
  ${PROJECT_SOURCE_DIR}/examples/dwr/dwr.hatp
  ${PROJECT_SOURCE_DIR}/examples/dwr/problem.hatp
  ${PROJECT_SOURCE_DIR}/examples/cleantable/cleantable.hatp
  ${PROJECT_SOURCE_DIR}/examples/cleantable/problem.hatp)
add_custom_command(
  OUTPUT ${EMBED_HEADER}
  COMMAND ${CMAKE_COMMAND} -DOUT=${EMBED_HEADER} -DSRC=${PROJECT_SOURCE_DIR}
          -P ${PROJECT_SOURCE_DIR}/cli/embed.cmake
  DEPENDS ${EMBED_INPUTS} ${PROJECT_SOURCE_DIR}/cli/embed.cmake)
add_custom_target(hatp_embedded DEPENDS ${EMBED_HEADER})

add_library(hatp_examples INTERFACE)
target_include_directories(hatp_examples INTERFACE ${CMAKE_CURRENT_BINARY_DIR})
add_dependencies(hatp_examples hatp_embedded)

add_executable(hatp hatp.cpp)
target_link_libraries(hatp PRIVATE hatp_planner hatp_examples CLI11::CLI11)
add_dependencies(hatp hatp_embedded)

add_test(NAME cli_end_to_end COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tests/cli_test.sh $<TARGET_FILE:hatp> ${PROJECT_SOURCE_DIR})
