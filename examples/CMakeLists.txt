set_property(DIRECTORY PROPERTY LABELS examples)

# The examples are embedded so `hatp demo` and `hatpd` need no files at run time.
set(EMBED_HEADER ${CMAKE_CURRENT_BINARY_DIR}/embedded_examples.hpp)
set(EMBED_INPUTS
  ${CMAKE_CURRENT_SOURCE_DIR}/dwr/dwr.hatp
  ${CMAKE_CURRENT_SOURCE_DIR}/dwr/problem.hatp
  ${CMAKE_CURRENT_SOURCE_DIR}/cleantable/cleantable.hatp
  ${CMAKE_CURRENT_SOURCE_DIR}/cleantable/problem.hatp)
add_custom_command(
  OUTPUT ${EMBED_HEADER}
  COMMAND ${CMAKE_COMMAND} -DOUT=${EMBED_HEADER} -DSRC=${PROJECT_SOURCE_DIR}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed.cmake
  DEPENDS ${EMBED_INPUTS} ${CMAKE_CURRENT_SOURCE_DIR}/embed.cmake)
add_custom_target(hatp_embedded DEPENDS ${EMBED_HEADER})
add_library(hatp_examples INTERFACE)
target_include_directories(hatp_examples INTERFACE ${CMAKE_CURRENT_BINARY_DIR})
add_dependencies(hatp_examples hatp_embedded)
add_subdirectory(embed)
