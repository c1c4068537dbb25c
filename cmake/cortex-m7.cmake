# Cortex-M7 CPU flags (i.MX RT1062 on the Teensy 4.1; QEMU mps2-an500).
# fpv5-d16: single and double precision FPU, 16 double registers.
set(NMPCM_CPU_FLAGS "-mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard")
set(CMAKE_C_FLAGS_INIT "${NMPCM_CPU_FLAGS} -ffunction-sections -fdata-sections")
set(CMAKE_CXX_FLAGS_INIT "${NMPCM_CPU_FLAGS} -D_GNU_SOURCE -ffunction-sections -fdata-sections -fno-exceptions -fno-rtti -fno-threadsafe-statics -fno-use-cxa-atexit")
set(CMAKE_ASM_FLAGS_INIT "${NMPCM_CPU_FLAGS}")
set(CMAKE_EXE_LINKER_FLAGS_INIT "${NMPCM_CPU_FLAGS} -Wl,--gc-sections")
