# Campaigns (host/campaign): parsing, expansion, judging without the rig
# ("unit"); real campaigns of nmpcm-rig runs, locally and through a Slurm
# cluster started by the test ("closed-loop").
if(TARGET nmpcm_campaign)
  add_executable(test_campaign_unit test_campaign_unit.cpp)
  target_link_libraries(test_campaign_unit PRIVATE nmpcm_campaign GTest::gtest_main)
  target_compile_options(test_campaign_unit PRIVATE ${NMPCM_HOST_WARNINGS})
  gtest_discover_tests(test_campaign_unit PROPERTIES LABELS "unit" DISCOVERY_TIMEOUT 30)

  add_executable(test_campaign_run test_campaign_run.cpp)
  target_link_libraries(test_campaign_run PRIVATE nmpcm_campaign GTest::gtest_main)
  target_compile_options(test_campaign_run PRIVATE ${NMPCM_HOST_WARNINGS})
  target_compile_definitions(test_campaign_run PRIVATE
    NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>" NMPCM_CAMPAIGN_EXE="$<TARGET_FILE:nmpcm-campaign>")
  add_dependencies(test_campaign_run nmpcm-rig nmpcm-campaign)
  gtest_discover_tests(test_campaign_run PROPERTIES LABELS "closed-loop" TIMEOUT 180 DISCOVERY_TIMEOUT 30)

  add_executable(test_campaign_slurm test_campaign_slurm.cpp)
  target_link_libraries(test_campaign_slurm PRIVATE nmpcm_campaign GTest::gtest_main)
  target_compile_options(test_campaign_slurm PRIVATE ${NMPCM_HOST_WARNINGS})
  target_compile_definitions(test_campaign_slurm PRIVATE
    NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>" NMPCM_CAMPAIGN_EXE="$<TARGET_FILE:nmpcm-campaign>")
  add_dependencies(test_campaign_slurm nmpcm-rig nmpcm-campaign)
  gtest_discover_tests(test_campaign_slurm PROPERTIES LABELS "closed-loop" TIMEOUT 300 DISCOVERY_TIMEOUT 30)
endif()
