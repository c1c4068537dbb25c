# Board glue. host: the application for the host (library + pty executable);
# qemu_m7 and teensy41: bare metal, cross builds only.
if(CMAKE_CROSSCOMPILING)
  nmpcm_add_part(qemu_m7)
  nmpcm_add_part(teensy41)
else()
  nmpcm_add_part(host)
endif()
