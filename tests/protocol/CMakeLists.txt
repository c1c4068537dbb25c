# Tests of protocol/: codec and decoder units, and the libFuzzer target on the
# decoder with its seed corpus.
nmpcm_add_test(test_protocol LABEL unit
  SOURCES test_codec.cpp test_decoder.cpp
  LIBS nmpcm::protocol
  DEFINITIONS
    NMPCM_MESSAGES_DEF_PATH="${PROJECT_SOURCE_DIR}/protocol/include/nmpcm/protocol/messages.def")

# Seed-corpus generator (tests/protocol/corpus/ is its committed output:
# `build/bin/protocol_gen_corpus tests/protocol/corpus`).
add_executable(protocol_gen_corpus gen_corpus.cpp)
target_link_libraries(protocol_gen_corpus PRIVATE nmpcm::protocol)

# libFuzzer target on the Decoder. The project compiler is g++, so clang++
# builds it directly (a custom command, no second configure); not in the
# sanitizer build (it carries its own ASan + UBSan).
if(NOT NMPCM_SANITIZE)
  find_program(NMPCM_CLANGXX NAMES clang++-14 clang++ REQUIRED)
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
  nmpcm_add_command_test(fuzz_protocol_decoder_corpus LABEL fuzz DEPENDS protocol_gen_corpus
    COMMAND sh -c "rm -rf '${_fuzz_gen}' && mkdir -p '${_fuzz_gen}' && exec '$<TARGET_FILE:protocol_gen_corpus>' '${_fuzz_gen}'")
  set_tests_properties(fuzz_protocol_decoder_corpus PROPERTIES FIXTURES_SETUP fuzz_protocol_corpus)
  nmpcm_add_command_test(fuzz_protocol_decoder_25s LABEL fuzz DEPENDS fuzz_protocol_decoder
    COMMAND sh -c "rm -rf '${_fuzz_work}' && mkdir -p '${_fuzz_work}' && exec '${_fuzz_bin}' -max_total_time=25 -timeout=5 -rss_limit_mb=1024 -print_final_stats=1 -artifact_prefix='${_fuzz_work}/' '${_fuzz_work}' '${_fuzz_gen}' '${CMAKE_CURRENT_SOURCE_DIR}/corpus'")
  set_tests_properties(fuzz_protocol_decoder_25s PROPERTIES FIXTURES_REQUIRED fuzz_protocol_corpus)
else()
  message(STATUS "sanitizer build: no libFuzzer target (it carries its own ASan + UBSan)")
endif()
