# Tests mirror the source tree. Labels: unit (fast, also run under ASan+UBSan),
# closed-loop (simulation), qemu (Cortex-M7 under QEMU), fuzz (bounded runs).
find_package(GTest REQUIRED)
include(GoogleTest)
nmpcm_add_part(protocol)
nmpcm_add_part(fuzz)
nmpcm_add_part(core)
nmpcm_add_part(firmware)
nmpcm_add_part(sim)
nmpcm_add_part(host)
nmpcm_add_part(host_link)
nmpcm_add_part(host_faults)
nmpcm_add_part(m7)
