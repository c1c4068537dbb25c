# Host-side tools (heap, exceptions, double are fine here).
#   lcmtypes : LCM message types of the recorder (lcm-gen at build time)
#   metrics  : step-response / timing metric definitions (one place, tested)
#   link     : transports to the MCU (emulated, pty, qemu, serial) + fault layer
#   ipopt    : IPOPT-converged NMPC baseline
#   bench    : solver benchmarks
#   rig      : lockstep sessions, recorder, reports, replay
#   cli      : nmpcm-rig executable
add_subdirectory(lcmtypes)
add_subdirectory(metrics)
add_subdirectory(link)
add_subdirectory(faults)
add_subdirectory(ipopt)
add_subdirectory(bench)
add_subdirectory(rig)
add_subdirectory(cli)
add_subdirectory(campaign)
