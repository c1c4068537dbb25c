# Board glue. host: the application for the host (library + pty executable);
# qemu_m7 and teensy41: bare metal, cross builds only.
if(CMAKE_CROSSCOMPILING)
  add_subdirectory(qemu_m7)
  add_subdirectory(teensy41)
else()
  add_subdirectory(host)
endif()
