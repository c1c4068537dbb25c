# Host-side parts (owner of this file: rig). Minimal version in the link branch.
nmpcm_add_part(link)
