# firmware/: core (portable controllers), app (the MCU program), boards (glue).
# Everything here is built with nmpcm_strict(): no exceptions, no RTTI, float.
nmpcm_add_part(core)
nmpcm_add_part(app)
nmpcm_add_part(boards)
