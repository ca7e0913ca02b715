# Official clients of hatpd; every test runs against a real hatpd on an ephemeral port.
set_property(DIRECTORY PROPERTY LABELS clients)
find_program(NODE_EXECUTABLE node)
if(HATP_BUILD_CLIENTS)
  add_subdirectory(cpp)

  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  add_test(NAME python_client
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/python/tests/test_client.py
                   $<TARGET_FILE:hatpd>)
  set_tests_properties(python_client PROPERTIES TIMEOUT 120)
  if(NODE_EXECUTABLE)
    add_test(NAME js_client
             COMMAND ${NODE_EXECUTABLE} --test ${CMAKE_CURRENT_SOURCE_DIR}/js/test/client.test.js)
    set_tests_properties(js_client PROPERTIES TIMEOUT 120 ENVIRONMENT "HATPD=$<TARGET_FILE:hatpd>")
  endif()
endif()

if(NODE_EXECUTABLE AND HATP_BUILD_BROWSER_TESTS)
  # The TypeScript declarations, compiled by tsc from tests/browser's npm packages.
  add_test(NAME js_client_types
           COMMAND ${NODE_EXECUTABLE} --test ${PROJECT_SOURCE_DIR}/tests/browser/types.test.js)
  set_tests_properties(js_client_types PROPERTIES TIMEOUT 120 LABELS "clients;browser")

  # The page served at /, in Debian's Chromium through playwright-core (tests/browser; its
  # node_modules come from `npm ci`, which scripts/setup.sh test runs). Skipped, with a
  # message, only when /usr/bin/chromium is absent. Screenshots go to this build directory.
  set(BROWSER_SHOTS ${CMAKE_BINARY_DIR}/browser-screenshots)
  add_test(NAME web_page_browser
           COMMAND ${NODE_EXECUTABLE} --test ${PROJECT_SOURCE_DIR}/tests/browser/page.test.js
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/browser)
  set_tests_properties(web_page_browser PROPERTIES TIMEOUT 180
    LABELS "server;browser"
    ENVIRONMENT "HATPD=$<TARGET_FILE:hatpd>;SCREENSHOT_DIR=${BROWSER_SHOTS};PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1"
    SKIP_REGULAR_EXPRESSION "# SKIP")
elseif(NOT NODE_EXECUTABLE)
  message(WARNING "node not found: the JavaScript client and browser tests are not registered")
endif()
