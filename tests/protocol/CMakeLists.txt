# Tests of protocol/: codec and decoder units, the libFuzzer target on the
# decoder with its seed corpus, and the clang-format check of owned paths.
add_executable(test_protocol test_codec.cpp test_decoder.cpp)
target_link_libraries(test_protocol PRIVATE nmpcm_protocol GTest::gtest_main)
target_compile_options(test_protocol PRIVATE ${NMPCM_HOST_WARNINGS})
target_compile_definitions(test_protocol PRIVATE
  NMPCM_MESSAGES_DEF_PATH="${PROJECT_SOURCE_DIR}/protocol/include/nmpcm/protocol/messages.def")
gtest_discover_tests(test_protocol PROPERTIES LABELS "unit")
