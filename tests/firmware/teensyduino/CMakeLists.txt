# The Teensyduino glue on the host, over a fake of the core calls it makes
# (fake_arduino.*: the declarations of compile_check/Arduino.h, simulated time).
set(_td ${PROJECT_SOURCE_DIR}/firmware/boards/teensy41/teensyduino)
nmpcm_add_test(test_teensyduino_glue LABEL unit
  SOURCES test_teensyduino_board.cpp fake_arduino.cpp
    ${_td}/src/teensyduino_board.cpp ${_td}/src/nmpcm_teensyduino.cpp
    ${_td}/src/build_id_teensyduino.cpp
  LIBS nmpcm::board_host nmpcm::app
  INCLUDES ${_td}/compile_check ${_td}/src ${CMAKE_CURRENT_SOURCE_DIR}/..)
