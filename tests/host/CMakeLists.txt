# Host tests, mirroring host/.
add_subdirectory(metrics)
add_subdirectory(link)
add_subdirectory(faults)
add_subdirectory(ipopt)
add_subdirectory(rig)
add_subdirectory(cli)
add_subdirectory(campaign)
