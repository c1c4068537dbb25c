# Test registration, one helper for every test of the project.
#
# nmpcm_add_test(<target> LABEL <label> SOURCES <files...>
#                [LIBS <targets...>] [INCLUDES <dirs...>] [DEFINITIONS <defs...>]
#                [DEPENDS <targets...>] [TIMEOUT <s>] [ENVIRONMENT <k=v...>]
#                [TEST_PREFIX <p>] [TEST_FILTER <f>])
#   A GoogleTest executable (linked with gtest_main, host warnings on), its tests discovered
#   after the build and labelled <label>. DEPENDS names executables the tests start
#   (nmpcm-mcu-host, nmpcm-rig): they are built first.
#
# nmpcm_add_command_test(<name> LABEL <label> COMMAND <cmd...>
#                        [DEPENDS <targets...>] [TIMEOUT <s>] [ENVIRONMENT <k=v...>]
#                        [WORKING_DIRECTORY <dir>] [SKIP_RETURN_CODE <rc>])
#   A test that runs a command (a script, a test executable with arguments).
#
# Labels: unit (fast; also run under ASan+UBSan), closed-loop (simulation), qemu (Cortex-M7
# under QEMU), fuzz (bounded libFuzzer runs), render (EGL + ffmpeg), board (real hardware
# checks, skipped without it).
#
# Every test target and every DEPENDS target is collected per label: the target
# nmpcm_<label>_tests (e.g. nmpcm_unit_tests) builds exactly what that label's tests run, so
# the sanitizer tree builds only its unit tests (scripts/test.sh).
include(GoogleTest)

set(NMPCM_TEST_LABELS unit closed-loop qemu fuzz render board)

function(_nmpcm_test_label_check label)
  if(NOT label IN_LIST NMPCM_TEST_LABELS)
    message(FATAL_ERROR "nmpcm test label '${label}' is not one of: ${NMPCM_TEST_LABELS}")
  endif()
endfunction()

function(_nmpcm_test_collect label)
  string(REPLACE "-" "_" _key "${label}")
  set_property(GLOBAL APPEND PROPERTY NMPCM_TEST_TARGETS_${_key} ${ARGN})
endfunction()

function(nmpcm_add_test target)
  cmake_parse_arguments(ARG "" "LABEL;TIMEOUT;TEST_PREFIX;TEST_FILTER"
    "SOURCES;LIBS;INCLUDES;DEFINITIONS;DEPENDS;ENVIRONMENT" ${ARGN})
  if(NOT ARG_LABEL OR NOT ARG_SOURCES)
    message(FATAL_ERROR "nmpcm_add_test(${target}): LABEL and SOURCES are required")
  endif()
  _nmpcm_test_label_check(${ARG_LABEL})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  add_executable(${target} ${ARG_SOURCES})
  # A test executable's files compile as one unity unit: they share their heavy headers
  # (gtest, the rig's, JSON, Asio), which otherwise dominate the test build on two cores.
  set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
  target_link_libraries(${target} PRIVATE ${ARG_LIBS} GTest::gtest_main)
  if(ARG_INCLUDES)
    target_include_directories(${target} PRIVATE ${ARG_INCLUDES})
  endif()
  if(ARG_DEFINITIONS)
    target_compile_definitions(${target} PRIVATE ${ARG_DEFINITIONS})
  endif()
  target_compile_options(${target} PRIVATE ${NMPCM_HOST_WARNINGS})
  if(ARG_DEPENDS)
    add_dependencies(${target} ${ARG_DEPENDS})
  endif()
  set(_opts)
  if(ARG_TEST_PREFIX)
    list(APPEND _opts TEST_PREFIX ${ARG_TEST_PREFIX})
  endif()
  if(ARG_TEST_FILTER)
    list(APPEND _opts TEST_FILTER ${ARG_TEST_FILTER})
  endif()
  set(_props LABELS ${ARG_LABEL} TIMEOUT ${ARG_TIMEOUT})
  if(ARG_ENVIRONMENT)
    list(APPEND _props ENVIRONMENT "${ARG_ENVIRONMENT}")
  endif()
  gtest_discover_tests(${target} ${_opts} DISCOVERY_TIMEOUT 60 PROPERTIES ${_props})
  _nmpcm_test_collect(${ARG_LABEL} ${target} ${ARG_DEPENDS})
endfunction()

function(nmpcm_add_command_test name)
  cmake_parse_arguments(ARG "" "LABEL;TIMEOUT;WORKING_DIRECTORY;SKIP_RETURN_CODE"
    "COMMAND;DEPENDS;ENVIRONMENT" ${ARGN})
  if(NOT ARG_LABEL OR NOT ARG_COMMAND)
    message(FATAL_ERROR "nmpcm_add_command_test(${name}): LABEL and COMMAND are required")
  endif()
  _nmpcm_test_label_check(${ARG_LABEL})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  if(ARG_WORKING_DIRECTORY)
    add_test(NAME ${name} COMMAND ${ARG_COMMAND} WORKING_DIRECTORY ${ARG_WORKING_DIRECTORY})
  else()
    add_test(NAME ${name} COMMAND ${ARG_COMMAND})
  endif()
  set_tests_properties(${name} PROPERTIES LABELS ${ARG_LABEL} TIMEOUT ${ARG_TIMEOUT})
  if(ARG_ENVIRONMENT)
    set_tests_properties(${name} PROPERTIES ENVIRONMENT "${ARG_ENVIRONMENT}")
  endif()
  if(DEFINED ARG_SKIP_RETURN_CODE)
    set_tests_properties(${name} PROPERTIES SKIP_RETURN_CODE ${ARG_SKIP_RETURN_CODE})
  endif()
  if(ARG_DEPENDS)
    _nmpcm_test_collect(${ARG_LABEL} ${ARG_DEPENDS})
  endif()
endfunction()

# nmpcm_add_expected_failure_test(<name> LABEL <label> EXPECT <regex> COMMAND <cmd...> ...)
#   A test of a check itself: passes only when the command exits non-zero AND its output
#   matches <regex> (the failure it names), so a missing file or any other error fails it.
function(nmpcm_add_expected_failure_test name)
  cmake_parse_arguments(ARG "" "EXPECT" "COMMAND" ${ARGN})
  if(NOT ARG_EXPECT)
    message(FATAL_ERROR "nmpcm_add_expected_failure_test(${name}): EXPECT is required")
  endif()
  # Everything else (LABEL, TIMEOUT, DEPENDS, ...) is nmpcm_add_command_test()'s.
  nmpcm_add_command_test(${name} ${ARG_UNPARSED_ARGUMENTS}
    COMMAND ${PROJECT_SOURCE_DIR}/tests/expect_failure.sh "${ARG_EXPECT}" ${ARG_COMMAND})
endfunction()

# Called once at the end of the top level: one build target per label.
function(nmpcm_add_test_label_targets)
  foreach(label IN LISTS NMPCM_TEST_LABELS)
    string(REPLACE "-" "_" _key "${label}")
    get_property(_targets GLOBAL PROPERTY NMPCM_TEST_TARGETS_${_key})
    add_custom_target(nmpcm_${_key}_tests)
    if(_targets)
      list(REMOVE_DUPLICATES _targets)
      add_dependencies(nmpcm_${_key}_tests ${_targets})
    endif()
  endforeach()
endfunction()
