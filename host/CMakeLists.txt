# Host-side tools (heap, exceptions, double are fine here).
#   lcmtypes : LCM message types of the recorder (lcm-gen at build time)
#   metrics  : step-response / timing metric definitions (one place, tested)
#   link     : transports to the MCU (emulated, pty, qemu, serial) + fault layer
#   ipopt    : IPOPT-converged NMPC baseline
#   bench    : solver benchmarks
#   rig      : lockstep sessions, recorder, reports, replay
#   cli      : nmpcm-rig executable
nmpcm_add_part(lcmtypes)
nmpcm_add_part(metrics)
nmpcm_add_part(link)
nmpcm_add_part(faults)
nmpcm_add_part(ipopt)
nmpcm_add_part(bench)
nmpcm_add_part(rig)
nmpcm_add_part(cli)
nmpcm_add_part(campaign)
