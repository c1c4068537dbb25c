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
# builds it directly; not in the sanitizer build (it carries its own ASan).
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
  # Bounded run: 10 s or 200000 executions, whichever comes first; new
  # inputs go to a work dir in the build tree, never into the repo's corpus.
  set(_fuzz_work ${CMAKE_CURRENT_BINARY_DIR}/fuzz-work-decoder)
  add_test(NAME fuzz_protocol_decoder_smoke
    COMMAND sh -c "mkdir -p '${_fuzz_work}' && exec '${_fuzz_bin}' -max_total_time=10 -runs=200000 -print_final_stats=1 -artifact_prefix='${_fuzz_work}/' '${_fuzz_work}' '${CMAKE_CURRENT_SOURCE_DIR}/corpus'")
  set_tests_properties(fuzz_protocol_decoder_smoke PROPERTIES LABELS "fuzz" TIMEOUT 120)
else()
  message(STATUS "clang++ not found (or NMPCM_SANITIZE): no libFuzzer target")
endif()

# clang-format check of the paths the protocol developer owns (widen with more dirs).
add_test(NAME format
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/format-check.sh protocol host/faults tests/protocol tests/host_faults
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(format PROPERTIES LABELS "unit")
