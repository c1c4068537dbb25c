# Teensy 4.1 (i.MX RT1062). Cross build only; nothing here can run in this
# environment (no board).
#  - teensyduino/: glue over the user's Teensyduino core (USB serial), built by
#    PlatformIO or the Arduino IDE; here compile-checked with the strict flags
#    against teensyduino/compile_check/Arduino.h (declarations only), tested on
#    the host over a fake of those declarations (tests/firmware/teensyduino), and
#    built against a real core by scripts/check_teensy_core.sh.
#  - the bare-metal image below (boot headers, LPUART6), built and size-checked.
#  - nmpcm-teensy41-firmware.elf / .hex: the App over TeensyBoard, protocol on
#    LPUART6 (pins 0/1). Flash: teensy_loader_cli --mcu=TEENSY41 -w -v <hex>.
add_library(nmpcm_teensyduino_compile_check OBJECT
  teensyduino/src/teensyduino_board.cpp teensyduino/src/nmpcm_teensyduino.cpp
  teensyduino/src/build_id_teensyduino.cpp teensyduino/pio_main.cpp)
target_include_directories(nmpcm_teensyduino_compile_check SYSTEM PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/teensyduino/compile_check)
target_include_directories(nmpcm_teensyduino_compile_check PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/teensyduino/src)
target_link_libraries(nmpcm_teensyduino_compile_check PRIVATE nmpcm::app)
nmpcm_strict(nmpcm_teensyduino_compile_check)

enable_language(ASM)
set(_t41_ld ${CMAKE_CURRENT_SOURCE_DIR}/imxrt1062_t41.ld)
add_executable(nmpcm-teensy41-firmware
  src/boot_header.cpp src/ivt.S src/startup.cpp src/teensy_board.cpp src/main.cpp)
set_target_properties(nmpcm-teensy41-firmware PROPERTIES SUFFIX ".elf" LINK_DEPENDS ${_t41_ld})
target_include_directories(nmpcm-teensy41-firmware PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nmpcm-teensy41-firmware PRIVATE nmpcm::app)
target_link_options(nmpcm-teensy41-firmware PRIVATE
  -T${_t41_ld} -nostartfiles --specs=nano.specs --specs=nosys.specs
  -Wl,--defsym=__stack_size=32768
  -Wl,-Map=$<TARGET_FILE:nmpcm-teensy41-firmware>.map -Wl,--print-memory-usage)
nmpcm_strict(nmpcm-teensy41-firmware)
# Static RAM budget: the 512 kB DTCM less the 32 kB stack; flash: 8 MB less 256 kB.
nmpcm_m7_size(nmpcm-teensy41-firmware RAM_BUDGET 491520 FLASH_BUDGET 8126464)
nmpcm_no_heap(nmpcm-teensy41-firmware)
add_custom_command(TARGET nmpcm-teensy41-firmware POST_BUILD
  COMMAND ${CMAKE_OBJCOPY} -O ihex -R .bss $<TARGET_FILE:nmpcm-teensy41-firmware>
    $<TARGET_FILE_DIR:nmpcm-teensy41-firmware>/nmpcm-teensy41-firmware.hex
  VERBATIM)
