# Tests of protocol/: codec and decoder units, the libFuzzer target on the
# decoder with its seed corpus, and the clang-format check of owned paths.
add_executable(test_protocol test_codec.cpp test_decoder.cpp)
target_link_libraries(test_protocol PRIVATE nmpcm_protocol GTest::gtest_main)
target_compile_options(test_protocol PRIVATE ${NMPCM_HOST_WARNINGS})
target_compile_definitions(test_protocol PRIVATE
  NMPCM_MESSAGES_DEF_PATH="${PROJECT_SOURCE_DIR}/protocol/include/nmpcm/protocol/messages.def")
gtest_discover_tests(test_protocol PROPERTIES LABELS "unit")

# Seed-corpus generator (tests/protocol/corpus/ is its committed output:
# `build/bin/protocol_gen_corpus tests/protocol/corpus`).
add_executable(protocol_gen_corpus gen_corpus.cpp)
target_link_libraries(protocol_gen_corpus PRIVATE nmpcm_protocol)

# libFuzzer target on the Decoder. The project compiler is g++, so clang++
# builds it directly (a custom command, no second configure); not in the
# sanitizer build (it carries its own ASan + UBSan).
find_program(NMPCM_CLANGXX NAMES clang++-14 clang++)
if(NMPCM_CLANGXX AND NOT NMPCM_SANITIZE)
  set(_fuzz_bin ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/fuzz_protocol_decoder)
  file(GLOB _protocol_headers ${PROJECT_SOURCE_DIR}/protocol/include/nmpcm/protocol/*)
  add_custom_command(OUTPUT ${_fuzz_bin}
    COMMAND ${NMPCM_CLANGXX} -std=c++17 -O1 -g -fno-omit-frame-pointer
      -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
      -I${PROJECT_SOURCE_DIR}/protocol/include
      ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_decoder.cpp -o ${_fuzz_bin}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_decoder.cpp ${_protocol_headers}
    COMMENT "clang++ libFuzzer target fuzz_protocol_decoder"
    VERBATIM)
  add_custom_target(fuzz_protocol_decoder ALL DEPENDS ${_fuzz_bin})
  # Bounded run (25 s; with fuzz_app_30s the fuzz label totals 55 s) from a corpus
  # generated at test time (fixture) plus the
  # committed one; new inputs go to a work dir in the build tree, never into the
  # repo (scripts/fuzz.sh runs long campaigns and merges what they find).
  set(_fuzz_work ${CMAKE_CURRENT_BINARY_DIR}/fuzz-work-decoder)
  set(_fuzz_gen ${CMAKE_CURRENT_BINARY_DIR}/fuzz-corpus-generated)
  add_test(NAME fuzz_protocol_decoder_corpus
    COMMAND sh -c "rm -rf '${_fuzz_gen}' && mkdir -p '${_fuzz_gen}' && exec '$<TARGET_FILE:protocol_gen_corpus>' '${_fuzz_gen}'")
  set_tests_properties(fuzz_protocol_decoder_corpus PROPERTIES
    LABELS "fuzz" FIXTURES_SETUP fuzz_protocol_corpus)
  add_test(NAME fuzz_protocol_decoder_25s
    COMMAND sh -c "rm -rf '${_fuzz_work}' && mkdir -p '${_fuzz_work}' && exec '${_fuzz_bin}' -max_total_time=25 -timeout=5 -rss_limit_mb=1024 -print_final_stats=1 -artifact_prefix='${_fuzz_work}/' '${_fuzz_work}' '${_fuzz_gen}' '${CMAKE_CURRENT_SOURCE_DIR}/corpus'")
  set_tests_properties(fuzz_protocol_decoder_25s PROPERTIES
    LABELS "fuzz" TIMEOUT 120 FIXTURES_REQUIRED fuzz_protocol_corpus)
else()
  message(STATUS "clang++ not found (or NMPCM_SANITIZE): no libFuzzer target")
endif()

# clang-format check of the link/faults/protocol paths (.clang-format at the top).
find_program(NMPCM_CLANG_FORMAT NAMES clang-format-14 clang-format)
if(NMPCM_CLANG_FORMAT)
  add_test(NAME format_protocol_link
    COMMAND sh -c "find protocol host/link host/faults tests/protocol tests/host_link tests/host_faults \\( -name '*.cpp' -o -name '*.hpp' \\) 2>/dev/null | xargs '${NMPCM_CLANG_FORMAT}' --dry-run --Werror"
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(format_protocol_link PROPERTIES LABELS "unit")
endif()
