# nmpcm_link: the rig's byte links (emulated, pty, qemu, serial) behind one Transport.
find_package(Threads REQUIRED)
find_package(Boost 1.74 REQUIRED)

add_library(nmpcm_link STATIC
  src/transport.cpp
  src/clock_sync.cpp)
target_include_directories(nmpcm_link PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nmpcm_link PUBLIC Boost::headers Threads::Threads)
target_compile_options(nmpcm_link PRIVATE ${NMPCM_HOST_WARNINGS})
