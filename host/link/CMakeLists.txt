# nmpcm_link: the rig's byte links (emulated, pty, qemu, serial) behind one Transport.
find_package(Threads REQUIRED)
find_package(Boost 1.74 REQUIRED)

add_library(nmpcm_link STATIC
  src/transport.cpp
  src/serial_transport.cpp
  src/process_transport.cpp
  src/child_process.cpp
  src/clock_sync.cpp)
add_library(nmpcm::link ALIAS nmpcm_link)
target_include_directories(nmpcm_link PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nmpcm_link PUBLIC Boost::headers Threads::Threads)
target_compile_options(nmpcm_link PRIVATE ${NMPCM_HOST_WARNINGS})
# Where open_transport looks for nmpcm-mcu-host and the Cortex-M7 images by default.
target_compile_definitions(nmpcm_link PRIVATE
  NMPCM_LINK_DEFAULT_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
  NMPCM_LINK_DEFAULT_M7_DIR="${CMAKE_BINARY_DIR}/m7/bin")

# "emulated" is the rig's in-process EmulatedMcu (host/rig wraps it; it catches the
# kNotImplemented that open_transport throws for it here).
target_compile_definitions(nmpcm_link PUBLIC NMPCM_LINK_HAVE_EMULATED=0)
