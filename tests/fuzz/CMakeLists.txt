# Fuzzing of the firmware App's byte input path (the protocol decoder's target is in
# tests/protocol): the libFuzzer target fuzz_app, its seed generator, the bounded ctest
# run (label fuzz) and the replay of the committed corpus as a unit test.

# Seed generator (input format: app_input.hpp); tests/fuzz/corpus/app/ holds its output
# merged with what campaigns found (scripts/fuzz.sh app).
add_executable(fuzz_app_gen_corpus gen_app_corpus.cpp)
target_link_libraries(fuzz_app_gen_corpus PRIVATE nmpcm::protocol)
target_compile_options(fuzz_app_gen_corpus PRIVATE ${NMPCM_HOST_WARNINGS})

# The same harness built by g++ against the real nmpcm_app: every committed corpus input
# and every regression input (a crash the fuzzer found, kept after the fix) replayed with
# all invariants checked. Runs in the ASan+UBSan build too (label unit).
nmpcm_add_test(test_fuzz_app_corpus LABEL unit
  SOURCES test_fuzz_app_corpus.cpp fuzz_app.cpp
  LIBS nmpcm::app nmpcm::protocol nmpcm::core
  DEFINITIONS
    NMPCM_FUZZ_APP_CORPUS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/corpus/app"
    NMPCM_FUZZ_APP_REGRESSION_DIR="${CMAKE_CURRENT_SOURCE_DIR}/regressions/app")

# libFuzzer target: clang++ builds harness + App in one custom command (the project
# compiler is g++), with the App's compile definitions, so it has the same layout and
# NMPC sizes as the firmware. Not in the sanitizer build (it carries its own ASan + UBSan).
# The controller core gets no coverage instrumentation (coverage_ignorelist.txt): its
# numeric loops cost 5x the run time and are not the input path; ASan/UBSan still cover it.
if(NOT NMPCM_SANITIZE)
  find_program(NMPCM_CLANGXX NAMES clang++-14 clang++ REQUIRED)
  set(_bin ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/fuzz_app)
  file(GLOB _deps
    ${PROJECT_SOURCE_DIR}/protocol/include/nmpcm/protocol/*
    ${PROJECT_SOURCE_DIR}/firmware/app/include/nmpcm/app/*
    ${PROJECT_SOURCE_DIR}/firmware/core/include/nmpcm/core/*)
  set(_defs "$<TARGET_PROPERTY:nmpcm_app,INTERFACE_COMPILE_DEFINITIONS>")
  add_custom_command(OUTPUT ${_bin}
    COMMAND ${NMPCM_CLANGXX} -std=c++17 -O2 -g -fno-omit-frame-pointer
      -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all
      -fsanitize-coverage-ignorelist=${CMAKE_CURRENT_SOURCE_DIR}/coverage_ignorelist.txt
      -Wall -Wextra "$<$<BOOL:${_defs}>:-D$<JOIN:${_defs},;-D>>"
      -I${CMAKE_CURRENT_SOURCE_DIR} -I${PROJECT_SOURCE_DIR}/firmware/app/include
      -I${PROJECT_SOURCE_DIR}/firmware/core/include -I${PROJECT_SOURCE_DIR}/protocol/include
      ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_app.cpp ${PROJECT_SOURCE_DIR}/firmware/app/src/app.cpp
      ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_build_id.cpp -o ${_bin}
    DEPENDS fuzz_app.cpp app_input.hpp fuzz_build_id.cpp coverage_ignorelist.txt
      ${PROJECT_SOURCE_DIR}/firmware/app/src/app.cpp ${_deps}
    COMMENT "clang++ libFuzzer target fuzz_app"
    COMMAND_EXPAND_LISTS VERBATIM)
  add_custom_target(fuzz_app ALL DEPENDS ${_bin})
  # Bounded run (30 s; with fuzz_protocol_decoder_25s the fuzz label totals 55 s) from
  # generated seeds plus the committed corpus; new inputs stay in the build tree.
  set(_work ${CMAKE_CURRENT_BINARY_DIR}/fuzz-work-app)
  set(_gen ${CMAKE_CURRENT_BINARY_DIR}/fuzz-corpus-app-generated)
  nmpcm_add_command_test(fuzz_app_corpus LABEL fuzz DEPENDS fuzz_app_gen_corpus
    COMMAND sh -c "rm -rf '${_gen}' && mkdir -p '${_gen}' && exec '$<TARGET_FILE:fuzz_app_gen_corpus>' '${_gen}'")
  set_tests_properties(fuzz_app_corpus PROPERTIES FIXTURES_SETUP fuzz_app_seeds)
  nmpcm_add_command_test(fuzz_app_30s LABEL fuzz DEPENDS fuzz_app
    COMMAND sh -c "rm -rf '${_work}' && mkdir -p '${_work}' && exec '${_bin}' -max_total_time=30 -max_len=4096 -timeout=10 -rss_limit_mb=1024 -print_final_stats=1 -artifact_prefix='${_work}/' '${_work}' '${_gen}' '${CMAKE_CURRENT_SOURCE_DIR}/corpus/app'")
  set_tests_properties(fuzz_app_30s PROPERTIES FIXTURES_REQUIRED fuzz_app_seeds)
else()
  message(STATUS "sanitizer build: no fuzz_app libFuzzer target (it carries its own ASan + UBSan)")
endif()
