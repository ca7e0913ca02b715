# Included by the top-level CMakeLists.txt when HATP_FUZZ is on, before any module: every
# object file gets the sanitizers and libFuzzer's coverage instrumentation (the fuzz targets
# link -fsanitize=fuzzer, which brings the driver).
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "HATP_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++ "
                      "-DCMAKE_C_COMPILER=clang); the compiler is ${CMAKE_CXX_COMPILER_ID}")
endif()
# -fno-sanitize-recover: a UBSan finding aborts, so libFuzzer records the input as a crash.
set(HATP_SANITIZE_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all
                        -fno-omit-frame-pointer
                        -fsanitize-ignorelist=${CMAKE_CURRENT_LIST_DIR}/ubsan_ignore.txt)
# The ignore list's hash on every command line: editing the list rebuilds (and misses ccache).
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
             ${CMAKE_CURRENT_LIST_DIR}/ubsan_ignore.txt)
file(MD5 ${CMAKE_CURRENT_LIST_DIR}/ubsan_ignore.txt HATP_UBSAN_IGNORE_MD5)
add_compile_options(${HATP_SANITIZE_FLAGS} -fsanitize=fuzzer-no-link
                    -DHATP_UBSAN_IGNORE=${HATP_UBSAN_IGNORE_MD5})
add_link_options(${HATP_SANITIZE_FLAGS})
