# Multi-agent human-robot scenario tests (issue 18): each file tells one story against a real
# hatpd with SQLite and simulated agents over Cyclone DDS (story.py). One DDS domain id each.
set_property(DIRECTORY PROPERTY LABELS scenario)
find_package(Python3 REQUIRED COMPONENTS Interpreter)
set(HATP_SCENARIOS sally_anne:210 kitchen:211 cleantable:212 event_stream:213)
foreach(entry ${HATP_SCENARIOS})
  string(REPLACE ":" ";" parts ${entry})
  list(GET parts 0 name)
  list(GET parts 1 domain)
  add_test(NAME scenario_${name}
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/${name}_test.py
                   $<TARGET_FILE:hatpd> $<TARGET_FILE:hatp-dds> ${domain})
  set_tests_properties(scenario_${name} PROPERTIES TIMEOUT 240 LABELS scenario)
endforeach()
