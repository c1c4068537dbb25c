# protocol/: the wire protocol, header-only (messages.def -> messages.hpp, codec.hpp).
# nmpcm_protocol carries only the include path, so host code that links it
# (with exceptions, iostream, ...) keeps its own flags; the strict MCU flags are
# enforced on nmpcm_protocol_instances, which compiles every encoder/decoder.
add_library(nmpcm_protocol INTERFACE)
add_library(nmpcm::protocol ALIAS nmpcm_protocol)
target_include_directories(nmpcm_protocol INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(nmpcm_protocol INTERFACE cxx_std_17)

# Every message encoded and decoded once, with -Werror -Wconversion ... on host
# and Cortex-M7; in the cross build its arm-none-eabi-size is printed.
add_library(nmpcm_protocol_instances STATIC src/protocol_instances.cpp)
target_link_libraries(nmpcm_protocol_instances PUBLIC nmpcm::protocol)
nmpcm_strict(nmpcm_protocol_instances)
if(CMAKE_CROSSCOMPILING)
  nmpcm_m7_size(nmpcm_protocol_instances FLASH_BUDGET 16384 RAM_BUDGET 1024)
endif()
