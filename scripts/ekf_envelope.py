#!/usr/bin/env python3
"""The EKF's envelope figures of docs/firmware.md ("Noise and delay envelope").

Flies hover, wind-hold, figure8 and figure8-fast-ekf on the EKF (estimator: ekf) with pid,
nmpc-pid and nmpc-full, lockstep on the emulated MCU (--virtual-cycles, zero control delay),
over IMU noise 1x / 5x / 20x the shipped density (accel 0.004 m/s^2/sqrt(Hz), gyro
0.0005 rad/s/sqrt(Hz)) and flow + range delays 0 / 10 / 30 / 50 ms (both sensors the same),
and prints one markdown table per scenario: the position RMSE over the scored window [cm]
(the scenario's scoring; wind-hold from 10 s), "div" when the run failed or the RMSE passed
1 m. The EKF is told the flow's and range's delays by the rig's Config (--ekf-delays
sensors, the rig's default); --compare flies each cell also with --ekf-delays firmware (no
delays sent: the firmware's fixed 15 ms flow, 0 range) and prints "firmware -> sensors".
  scripts/ekf_envelope.py                  # build/bin/nmpcm-rig, runs under runs/ekf-envelope/
  scripts/ekf_envelope.py --jobs 2 --metric max_error_m
  scripts/ekf_envelope.py --compare
"""
import argparse
import concurrent.futures
import itertools
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = ["hover", "wind-hold", "figure8", "figure8-fast-ekf"]
CONTROLLERS = ["pid", "nmpc-pid", "nmpc-full"]
NOISE = [1, 5, 20]
DELAYS_MS = [0, 10, 30, 50]


def run(rig, out, scenario, controller, noise, delay_ms, ekf_delays, metric):
    name = f"{scenario}-{controller}-n{noise}-d{delay_ms}-{ekf_delays}"
    folder = os.path.join(out, name)
    os.makedirs(folder, exist_ok=True)
    s = json.load(open(os.path.join(ROOT, "sim", "scenarios", scenario + ".json")))
    s["name"] = name
    s["estimator"] = "ekf"
    imu = s["sensors"]["imu"]
    imu["accel_noise_density"] = 0.004 * noise
    imu["gyro_noise_density"] = 0.0005 * noise
    s["sensors"]["flow"]["delay_s"] = delay_ms / 1000.0
    s["sensors"]["range"]["delay_s"] = delay_ms / 1000.0
    spec = os.path.join(folder, "scenario.json")
    json.dump(s, open(spec, "w"))
    r = subprocess.run([rig, "run", "--scenario", spec, "--controller", controller,
                        "--virtual-cycles", "--delay", "zero", "--ekf-delays", ekf_delays,
                        "--out", os.path.join(folder, "run"), "-q"], capture_output=True, text=True)
    try:
        rep = json.load(open(os.path.join(folder, "run", "report.json")))
    except (OSError, ValueError):
        return None
    value = rep.get(metric)
    if r.returncode != 0 or not rep.get("ok") or value is None or value != value or value > 1.0:
        return None
    return value


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--rig", default=os.path.join(os.environ.get("NMPCM_BUILD_DIR", os.path.join(ROOT, "build")), "bin", "nmpcm-rig"))
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "ekf-envelope"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--metric", default="rmse_m", help="report.json key: rmse_m | max_error_m")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--compare", action="store_true",
                    help="also fly --ekf-delays firmware; cells 'firmware -> sensors'")
    a = ap.parse_args()
    scenarios = a.scenarios.split(",")
    modes = ["firmware", "sensors"] if a.compare else ["sensors"]
    grid = list(itertools.product(scenarios, CONTROLLERS, NOISE, DELAYS_MS, modes))
    with concurrent.futures.ThreadPoolExecutor(a.jobs) as ex:
        results = dict(zip(grid, ex.map(lambda g: run(a.rig, a.out, *g, a.metric), grid)))

    def cell(v):
        return "div" if v is None else f"{100 * v:.1f}"
    for sc in scenarios:
        print(f"\n{sc}: {a.metric} [cm], EKF, emulated MCU, lockstep\n")
        head = "| controller | IMU noise | " + " | ".join(f"delay {d} ms" for d in DELAYS_MS) + " |"
        print(head)
        print("|" + "---|" * (2 + len(DELAYS_MS)))
        for c, n in itertools.product(CONTROLLERS, NOISE):
            cells = []
            for d in DELAYS_MS:
                cells.append(" -> ".join(cell(results[(sc, c, n, d, m)]) for m in modes))
            print(f"| {c} | {n}x | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
