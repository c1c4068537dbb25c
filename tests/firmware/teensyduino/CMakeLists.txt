# The Teensyduino glue on the host, over a fake of the core calls it makes
# (fake_arduino.*: the declarations of compile_check/Arduino.h, simulated time).
set(_td ${PROJECT_SOURCE_DIR}/firmware/boards/teensy41/teensyduino)
add_executable(test_teensyduino_glue test_teensyduino_board.cpp fake_arduino.cpp
  ${_td}/src/teensyduino_board.cpp ${_td}/src/nmpcm_teensyduino.cpp
  ${_td}/src/build_id_teensyduino.cpp)
target_include_directories(test_teensyduino_glue PRIVATE ${_td}/compile_check ${_td}/src
  ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(test_teensyduino_glue PRIVATE nmpcm_board_host nmpcm_app GTest::gtest_main)
target_compile_options(test_teensyduino_glue PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_teensyduino_glue PROPERTIES LABELS "unit" DISCOVERY_TIMEOUT 30)
