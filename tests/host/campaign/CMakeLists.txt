# Campaigns (host/campaign): parsing, expansion, judging without the rig
# ("unit"); real campaigns of nmpcm-rig runs, locally and through a Slurm
# cluster started by the test ("closed-loop").
if(TARGET nmpcm_campaign)
  # One test executable; closed-loop ones run the nmpcm-rig and nmpcm-campaign executables.
  function(nmpcm_campaign_test name label timeout)
    add_executable(${name} ${name}.cpp)
    target_link_libraries(${name} PRIVATE nmpcm_campaign GTest::gtest_main)
    target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../rig)
    target_compile_options(${name} PRIVATE ${NMPCM_HOST_WARNINGS})
    if(label STREQUAL "closed-loop")
      target_compile_definitions(${name} PRIVATE
        NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>" NMPCM_CAMPAIGN_EXE="$<TARGET_FILE:nmpcm-campaign>")
      add_dependencies(${name} nmpcm-rig nmpcm-campaign)
    endif()
    gtest_discover_tests(${name} PROPERTIES LABELS "${label}" TIMEOUT ${timeout} DISCOVERY_TIMEOUT 30)
  endfunction()
  nmpcm_campaign_test(test_campaign_unit "unit" 60)
  nmpcm_campaign_test(test_campaign_run "closed-loop" 180)
  nmpcm_campaign_test(test_campaign_slurm "closed-loop" 300)
endif()
