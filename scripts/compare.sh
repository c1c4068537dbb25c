#!/usr/bin/env bash
# The comparison table: runs the paper's step (paper-step, lockstep, zero delay,
# emulated MCU) with every controller -- pid, nmpc-pid, nmpc-full, and the
# IPOPT baseline nmpc-ipopt when the build has it -- and writes docs/results.md
# (the runs themselves go to runs/compare/<controller>/), then the overlay plots
# of all controllers (runs/compare/report/) and docs/results-position.png.
# Extra arguments go to `nmpcm-rig compare` (see `build/bin/nmpcm-rig compare --help`).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
nmpcm_install_packages
build="${NMPCM_BUILD_DIR:-$NMPCM_ROOT/build}"
if [ ! -f "$build/build.ninja" ]; then
  echo "[compare] configuring $build"
  cmake -S "$NMPCM_ROOT" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
echo "[compare] building nmpcm-rig"
cmake --build "$build" --target nmpcm-rig -j "${NMPCM_JOBS:-$(nproc)}" >/dev/null || \
  cmake --build "$build" --target nmpcm-rig -j "${NMPCM_JOBS:-$(nproc)}"
cd "$NMPCM_ROOT"
rm -rf runs/compare
"$build/bin/nmpcm-rig" compare --scenario paper-step --delay zero --out runs/compare \
  --results docs/results.md "$@"
runs=()
for d in runs/compare/*/; do [ -f "$d/run.lcm" ] && runs+=("${d%/}"); done
"$build/bin/nmpcm-rig" report "${runs[@]}" --out runs/compare/report >/dev/null
cp runs/compare/report/position.png docs/results-position.png
cat >>docs/results.md <<'MD'

## Position of every controller (paper-step)

![Position and reference per axis, every controller](results-position.png)

All plots of these runs: `build/bin/nmpcm-rig report runs/compare/*/` (written by `./scripts/compare.sh`
into `runs/compare/report/`, with `report.html`).

## The flight envelope: campaigns

Many runs over gusts, model mismatch, sensor noise and link faults, each judged by pass criteria
(docs/campaigns.md, specs in sim/campaigns/): [link faults](campaigns/link-faults/campaign.md),
[EKF sensor noise and delays](campaigns/ekf-sensors/campaign.md),
[model mismatch](campaigns/model-mismatch/campaign.md), [gust envelope](campaigns/gust-envelope/campaign.md);
what they found: docs/campaigns.md, "Results of the shipped campaigns".
MD
echo "[compare] docs/results.md, docs/results-position.png"
