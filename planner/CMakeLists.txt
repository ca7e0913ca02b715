set_property(DIRECTORY PROPERTY LABELS planner)

add_library(hatp_planner
  src/diagnostics.cpp
  src/parser.cpp
  src/compiler.cpp
  src/functions.cpp
  src/state.cpp
  src/eval.cpp
  src/search/engine.cpp
  src/search/deferred_bindings.cpp
  src/search/failure_memory.cpp
  src/search/goal_reachability.cpp
  src/search/indexed_bindings.cpp
  src/search/options.cpp
  src/search/restarts.cpp
  src/plan_io.cpp
  src/json_text.cpp
  src/verify.cpp
  src/hddl/lexer.cpp
  src/hddl/ir.cpp
  src/hddl/translator.cpp
  src/hddl/formulas.cpp
  src/hddl/methods.cpp
  src/hddl/pullup.cpp
  src/hddl/binding_order.cpp
  src/hddl/reverse_index.cpp
  src/hddl/compile.cpp
  src/hddl/options.cpp
  src/hddl/ipc_writer.cpp
  src/hddl_verify.cpp
  src/hddl_export.cpp
  src/streams.cpp
  src/plan_render.cpp
  src/social_rules.cpp
  src/planning.cpp
)
target_include_directories(hatp_planner PUBLIC include PRIVATE src)
target_link_libraries(hatp_planner PUBLIC nlohmann_json::nlohmann_json ${CMAKE_DL_LIBS})
set_target_properties(hatp_planner PROPERTIES POSITION_INDEPENDENT_CODE ON)

if(BUILD_TESTING OR NOT DEFINED BUILD_TESTING)
  add_subdirectory(tests)
endif()
