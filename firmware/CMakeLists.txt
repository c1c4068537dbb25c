# firmware/: core (portable controllers), app (the MCU program), boards (glue).
# Everything here is built with nmpcm_strict(): no exceptions, no RTTI, float.
add_subdirectory(core)
add_subdirectory(app)
add_subdirectory(boards)
