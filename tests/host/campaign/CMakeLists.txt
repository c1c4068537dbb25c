# Campaigns (host/campaign): parsing, expansion, judging without the rig ("unit"); real
# campaigns of `nmpcm-rig campaign` runs, locally and through a Slurm cluster started by the
# test ("closed-loop").
nmpcm_add_test(test_campaign_unit LABEL unit TIMEOUT 60
  SOURCES test_campaign_unit.cpp
  LIBS nmpcm::campaign
  INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/../rig)
foreach(_t test_campaign_run test_campaign_slurm)
  nmpcm_add_test(${_t} LABEL closed-loop TIMEOUT 300
    SOURCES ${_t}.cpp
    LIBS nmpcm::campaign
    INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/../rig
    DEFINITIONS NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>"
    DEPENDS nmpcm-rig)
endforeach()
