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
[model mismatch](campaigns/model-mismatch/campaign.md), [gust envelope](campaigns/gust-envelope/campaign.md),
[the envelope at random](campaigns/envelope-random/campaign.md) (trajectories, wind, gusts, mass, inertia, motor lag);
what they found: docs/campaigns.md, "Results of the shipped campaigns".

## Trajectory tracking (feed-forward from the uploaded trajectory)

The rig uploads every scenario's reference to the MCU at arming (docs/protocol.md,
"Trajectories"); the controllers read a `core::RefPoint` preview of it (docs/controller.md,
"References: a preview, feed-forward and yaw on the circle"). Lockstep on the emulated MCU,
truth estimator, delay zero; position-error-norm RMSE / max over the default scoring window
(1 s to the end); `figure8`, `figure8-fast` and `helix-yaw` start on their trajectory (its
velocity at t = 0):
`build/bin/nmpcm-rig run --scenario SCENARIO --controller CONTROLLER --mcu emulated` (report.json
`tracking.rmse_m`, `tracking.max_m`).

| scenario | pid | nmpc-pid | nmpc-full |
|---|---|---|---|
| `figure8` (4 m x 2 m, 10 s a lap, up to 1.8 m/s) | 3.93 cm / 10.7 cm | 3.76 cm / 10.9 cm | 0.35 cm / 1.6 cm |
| `figure8-fast` (10 m x 3 m, 10 s a lap, 3.1-3.7 m/s) | 7.93 cm / 19.1 cm | 7.51 cm / 19.2 cm | 1.16 cm / 5.8 cm |
| `helix-yaw` (r = 2 m, 10 s a lap, yaw 0 -> 90 deg) | 7.82 cm / 14.4 cm | 6.85 cm / 12.8 cm | 0.04 cm / 0.11 cm |

Goals: nmpc-full <= 5 cm on `figure8` and the helix, <= 10 cm on the >= 3 m/s figure eight;
pid and nmpc-pid <= 10 cm on `figure8`: all met. From rest (the drone at hover while the
reference already moves at 1.8 m/s) the first seconds of catching up dominate: nmpc-full on
`figure8` 18.6 cm from 1 s, 1.5 cm from 3 s, 0.26 cm from 6 s.

On the EKF (no truth feedback: IMU, flow and range with the noise and delays as shipped;
docs/firmware.md, "Estimator"), `figure8-fast-ekf` is `figure8-fast` with `"estimator": "ekf"`:
the session starts on the trajectory at 3.7 m/s, so the EKF starts in flight, before its first
range sample. Same command, seed 12 (the scenario's):

| scenario | pid | nmpc-pid | nmpc-full |
|---|---|---|---|
| `figure8-fast-ekf` (as `figure8-fast`, on the EKF) | 11.73 cm / 21.3 cm | 11.92 cm / 21.4 cm | 5.64 cm / 9.4 cm |

Goal: nmpc-full <= 15 cm on a >= 3 m/s figure eight on the EKF: met (`ClosedLoop.FastFigureEightOnTheEkfWithTheFullStateNmpcWithin15Cm`).
Over seeds 1, 2, 3, 4 and 12 (`--seed N`) nmpc-full stays within 5.3-6.2 cm. Most of the
gap to the truth estimator's 1.16 cm is the EKF's own x/y error (the flow's integrated
velocity error and the yaw the gyro drifts, 4.8-5.1 cm RMS along this path in
`test_firmware_ekf_flight`); the rest is the noisier state the controllers feed back. The
IPOPT baseline is not in this table: the rig feeds it the plant's truth, not the EKF, and no
feed-forward. Before the EKF's fixes (an in-flight start, yaw out of the covariance;
docs/firmware.md) the EKF diverged here: nmpc-full 11.1 m, pid 24 m.

The same on the core's model (`build/bin/test_core_tracking`: the core's own model as the
plant, double RK4; controllers in float, N = 10, S = 5, Ts = 0.02 s; the analytic trajectory
sampled into the preview; started on the trajectory; RMSE and max after 2 s), beside the same
trajectory given as raw setpoints (no feed-forward: the rig's figures before the upload):

| trajectory | pid | nmpc-pid | nmpc-full | same, raw setpoints (pid / nmpc-pid / nmpc-full) |
|---|---|---|---|---|
| `figure8` (4 m x 2 m, 10 s a lap, up to 1.8 m/s) | 3.2 cm / 10.6 cm | 3.1 cm / 10.9 cm | 0.4 mm / 2.8 mm | 1.95 m / 1.95 m / 1.24 m |
| `figure8` from rest at its start (scored after 6 s) | | | 3.9 mm / 2.1 cm | |
| `figure8-fast` (10 m x 3 m, 10 s a lap, 3.1 m/s along x, 3.7 m/s at the crossing) | 6.8 cm / 16.4 cm | 6.4 cm / 16.9 cm | 3.3 mm / 2.0 cm | |
| `helix-yaw` (r = 2 m, 10 s a lap, 0.1 m/s up, yaw 0 -> 90 deg) | 8.2 cm / 14.5 cm, yaw 0.009 rad | 7.2 cm / 12.9 cm, yaw 0.008 rad | < 0.1 mm, yaw < 0.001 rad | |

The raw-setpoint column is the same trajectory given as setpoints (no feed-forward, the step
guidance law): it reproduces the rig's figures of issue 15 (pid 1.95 m, nmpc-full 1.24 m on
`figure8`), so the gap between the columns is the feed-forward's. The PID tracks because its
attitude loop also gets the attitude references' rates and angular accelerations (from the
reference's jerk and snap); with velocity and acceleration feed-forward alone it stays at
0.55 m. From rest at the figure eight's start (the reference already at 1.8 m/s) the
full-state NMPC is back on it within about 5 s.

Yaw steps 0 -> 3.0 -> -3.0 rad (`yaw-steps-pi`): every controller takes the short way across
+-pi (core: `YawStepAcrossPiTakesTheShortWayEveryController`; rig:
`ClosedLoop.YawStepsAcrossPiTakeTheShortWayEveryController`). The PID and the NMPC-PID turn
3 rad in about 2 s (overshoot 14 % and 31 %); the full-state NMPC settles it in about 3.4 s
without overshoot (its yaw-rate guidance, docs/controller.md).

## The paper's PID, alone and under the NMPC (paper step)

`--pid-gains paper` runs the paper's own cascaded PID (`core::PaperPid`, gains from its
repository) as `pid` and as the NMPC-PID's reference source; `tuned` (the default) is this
project's. Settling in the 5 % band of the error norm.

| controller | core's model: settling / overshoot (largest axis) | rig: settling / overshoot (error norm) / ISE | paper (Table II) |
|---|---|---|---|
| pid, paper gains | 13.60 s / 24.4 % | 13.64 s / 0.0 % / 185.4 | PID 14.1 s / 25.2 % (ISE 75.4) |
| nmpc-pid, paper gains | 13.56 s / 26.8 % | 13.59 s / 0.0 % / 184.9 | NMPCM 8.6 s / 23.5 % (ISE 29.6) |
| pid, tuned | 5.32 s / 6.0 % | 5.33 s / 2.1 % / 131.0 | |
| nmpc-pid, tuned | 5.34 s / 6.1 % | 5.34 s / 2.0 % / 130.6 | |

Commands: `build/bin/test_core_paper_pid` (the core's model, float, N = 10; overshoot the
largest per-axis one, the paper PID's is in z); the rig (emulated MCU, lockstep, truth
estimator, no input-bound violation in any run; the rig's overshoot is the error norm's, and
the paper PID's z overshoot does not show in it):
`build/bin/nmpcm-rig run --scenario paper-step --controller pid|nmpc-pid --pid-gains paper|tuned --duration 30`.

**Does the paper's improvement reproduce? No.** The paper's PID row does: its gains on its
model settle in 13.6 s with 24 % overshoot against the paper's 14.1 s and 25.2 %. Its NMPCM row
does not: under the NMPC-PID layout the NMPC tracks the PID's own references (roll/pitch with
weight 12.5 and U1..U4 with 0.25/25.75 against 5.75 on z), so it flies what the PID flies,
with either gain set (within 0.1 s and 2.4 points; `NmpcPidFliesItsPidsStepWithEitherGainSet`).
What the paper's NMPCM gains over its PID must come from something this reproduction does not
have (its simulator's dynamics or timing, or references other than its published ones). The tuned PID settles in 5.3 s: no NMPC on
top of it is needed to beat the paper's figures, and the full-state NMPC settles in 3.4 s
(above).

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
