#!/usr/bin/env bash
# The main job: a lockstep rig session of the paper's step scenario with the
# NMPC (NMPC-PID, the paper's NMPCM) on the in-process emulated MCU. Prints
# progress, a summary and where the report is (runs/<date>-paper-step-...).
# Extra arguments go to `nmpcm-rig run` and override the defaults, e.g.
#   ./scripts/run.sh --controller nmpc-full --delay measured --out runs/mine
# (see `build/bin/nmpcm-rig run --help`).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
nmpcm_install_packages
build="${NMPCM_BUILD_DIR:-$NMPCM_ROOT/build}"
if [ ! -f "$build/build.ninja" ]; then
  echo "[run] configuring $build"
  cmake -S "$NMPCM_ROOT" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
# Only the rig and what it links (the firmware host board, sim, protocol).
echo "[run] building nmpcm-rig"
cmake --build "$build" --target nmpcm-rig -j "${NMPCM_JOBS:-$(nproc)}" >/dev/null || \
  cmake --build "$build" --target nmpcm-rig -j "${NMPCM_JOBS:-$(nproc)}"
cd "$NMPCM_ROOT"
exec "$build/bin/nmpcm-rig" run --scenario paper-step --controller nmpc-pid --mcu emulated --mode lockstep "$@"
