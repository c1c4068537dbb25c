# Host tests, mirroring host/. Each part's tests live in their own folder and
# are added only if the part's target exists (parts land independently).
nmpcm_add_part(metrics)
nmpcm_add_part(rig)
nmpcm_add_part(link)
nmpcm_add_part(ipopt)
nmpcm_add_part(bench)
nmpcm_add_part(cli)
nmpcm_add_part(campaign)
