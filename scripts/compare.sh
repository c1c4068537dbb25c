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

## Wind and gusts: the disturbance estimate

Written by `scripts/disturbances.sh` (called here): the scenarios `wind-hold` (1 N constant wind
along (+x, +y) / sqrt(2), error over 10-20 s) and `gust-in-wind` (1 N wind along +x, a 6 N gust
along +y for 1 s at 8 s; error from 8 s on), lockstep on the emulated MCU, delay zero, with the
truth estimator (its disturbance observer) and with the EKF (its disturbance states; the same
scenario with `"estimator": "ekf"`). Every controller cancels the estimate (docs/controller.md,
"Disturbance estimate"); before it, the 1 N wind left 1.5 m (pid, nmpc-pid) and 0.6 m
(nmpc-full), and the gust made nmpc-full diverge. "back within 5 cm": the last time after the
gust's end the error was above 5 cm, less the gust's end (11.00 = not back by the run's end).
Saturated: commands with `kFlagSaturated` (a rotor clipped, an input or the PID's tilt at its
bound). The EKF's x/y integrate the flow's velocity (not observable), so its runs drift by
about 10 cm even without wind.

MD
"$(dirname "${BASH_SOURCE[0]}")/disturbances.sh" >>docs/results.md
cat >>docs/results.md <<'MD'

Goals of the issue (lockstep, truth estimator): 1 N wind <= 2 cm for every controller: met
(pid 1.9 cm, nmpc-pid 1.7 cm, nmpc-full 0.01 cm). 6 N gust in wind: never divergent: met;
largest deviation <= 1 m and back within 5 cm within 3 s of the gust's end: **not met** (pid and
nmpc-pid 1.4 m and 4.1-4.2 s, nmpc-full 2.5 m and 6.3 s): the 0.1 N m torque bound turns the
0.29 rad of tilt the gust needs into about 1 s of rotation (1.3 rad/s^2 at most) each way, at the gust's start and
again at its end.
MD
echo "[compare] docs/results.md, docs/results-position.png"
