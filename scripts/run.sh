#!/usr/bin/env bash
# The main job: a lockstep rig session of the paper's step scenario with the
# NMPC (NMPC-PID, the paper's NMPCM) on the emulated MCU. Extra arguments are
# passed to `nmpcm-rig run` (see `build/bin/nmpcm-rig run --help`).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
nmpcm_install_packages
nmpcm_build "$NMPCM_ROOT/build" >/dev/null || nmpcm_build "$NMPCM_ROOT/build"
exec "$NMPCM_ROOT/build/bin/nmpcm-rig" run --scenario paper-step --controller nmpc-pid --mcu emulated --mode lockstep "$@"
