#!/usr/bin/env bash
# The disturbance figures of docs/results.md ("Wind and gusts"): the scenarios wind-hold
# (1 N constant wind) and gust-in-wind (6 N gust for 1 s in a 1 N wind) with pid, nmpc-pid and
# nmpc-full, lockstep on the emulated MCU, zero delay, each with the truth estimator (as
# shipped) and with the EKF (the same scenario with "estimator": "ekf"); then "any direction":
# gust-in-wind's 6 N gust turned to 0, 45, 90 and 180 deg (from +x), with its 1 N wind along +x
# and without wind, truth estimator. Prints two markdown tables on stdout; the runs go to
# runs/disturbances/<scenario>-<estimator>-<controller>/ and runs/disturbances/dir-*/.
#   scripts/disturbances.sh            # the table
#   scripts/compare.sh                 # writes both tables into docs/results.md
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${NMPCM_BUILD_DIR:-$root/build}"
rig="$build/bin/nmpcm-rig"
out="$root/runs/disturbances"
rm -rf "$out"
mkdir -p "$out"
# fly SCENARIO_FILE RUN_PREFIX: every controller, lockstep, zero delay; runs at PREFIX-<controller>.
fly() {
  for c in pid nmpc-pid nmpc-full; do
    "$rig" run --scenario "$1" --controller "$c" --delay zero --out "$2-$c" -q >/dev/null
    "$rig" export "$2-$c" --out "$2-$c/csv" >/dev/null
  done
}
for sc in wind-hold gust-in-wind; do
  python3 - "$root/sim/scenarios/$sc.json" "$out/$sc-ekf.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
s["estimator"] = "ekf"
s["name"] = s["name"] + "-ekf"
json.dump(s, open(sys.argv[2], "w"))
PY
  for est in truth ekf; do
    file="$root/sim/scenarios/$sc.json"
    [ "$est" = ekf ] && file="$out/$sc-ekf.json"
    fly "$file" "$out/$sc-$est"
  done
done
for wind in 0 1; do
  for ang in 0 45 90 180; do
    file="$out/gust-dir$ang-wind$wind.json"
    python3 - "$root/sim/scenarios/gust-in-wind.json" "$file" "$ang" "$wind" <<'PY'
import json, math, sys
s = json.load(open(sys.argv[1]))
a, w = math.radians(float(sys.argv[3])), float(sys.argv[4])
g = s["disturbances"]["gusts"][0]
f = math.hypot(*g["force_N"])
g["force_N"] = [round(f * math.cos(a), 9), round(f * math.sin(a), 9), 0]
s["disturbances"]["wind_N"] = [w, 0, 0]
s["name"] = f"gust-dir{sys.argv[3]}-wind{sys.argv[4]}"
json.dump(s, open(sys.argv[2], "w"))
PY
    fly "$file" "$out/dir-$ang-wind$wind"
  done
done
python3 - "$out" <<'PY'
import csv, json, math, os, sys
out = sys.argv[1]


def errors(d):
    rows = list(csv.DictReader(open(os.path.join(d, "csv", "NMPCM_TRUTH.csv"))))
    t0 = int(rows[0]["utime"])
    err = []
    for row in rows:
        t = (int(row["utime"]) - t0) * 1e-6
        e = math.sqrt(sum((float(row[a]) - float(row[f"ref_pos_W_m_{i}"])) ** 2
                          for i, a in enumerate("xyz")))
        err.append((t, e))
    return err


def saturated(d, from_s=0.0):
    rows = list(csv.DictReader(open(os.path.join(d, "csv", "NMPCM_COMMAND.csv"))))
    t0 = int(rows[0]["utime"]) if rows else 0
    return sum(1 for row in rows
               if int(row["flags"]) & 4 and (int(row["utime"]) - t0) * 1e-6 >= from_s - 1e-9)


print("| scenario | estimator | controller | window [s] | max error [m] | final error [m] "
      "| back within 5 cm after the gust's end [s] | ticks flagged saturated | diverged |")
print("|---|---|---|---|---|---|---|---|---|")
for sc in ["wind-hold", "gust-in-wind"]:
    for est in ["truth", "ekf"]:
        for c in ["pid", "nmpc-pid", "nmpc-full"]:
            d = os.path.join(out, f"{sc}-{est}-{c}")
            r = json.load(open(os.path.join(d, "report.json")))
            w0, w1 = r["scoring"]["start_s"], r["scoring"]["end_s"]
            err = errors(d)
            win = [e for t, e in err if w0 - 1e-9 <= t <= w1 + 1e-9]
            back = "-"
            if sc == "gust-in-wind":
                g = json.load(open(os.path.join(os.path.dirname(out), "..", "sim", "scenarios",
                                                f"{sc}.json")))["disturbances"]["gusts"][0]
                t_end = g["t_s"] + g["duration_s"]
                last_out = max([t for t, e in err if t >= t_end and e > 0.05], default=t_end)
                back = f"{last_out - t_end:.2f}"
            sat = saturated(d)
            diverged = "yes" if max(win) > 5.0 or not math.isfinite(max(win)) else "no"
            print(f"| {sc} | {est} | {c} | {w0:.0f} - {w1:.0f} | {max(win):.4f} | {win[-1]:.4f} "
                  f"| {back} | {sat} | {diverged} |")
print()
print("| gust direction [deg] | wind +x [N] | controller | max error [m] | back within 5 cm "
      "after the gust's end [s] | final error [m] | ticks flagged saturated | of them from 3 s "
      "after the gust's end | diverged |")
print("|---|---|---|---|---|---|---|---|---|")
for wind in [0, 1]:
    for ang in [0, 45, 90, 180]:
        for c in ["pid", "nmpc-pid", "nmpc-full"]:
            d = os.path.join(out, f"dir-{ang}-wind{wind}-{c}")
            err = errors(d)
            win = [e for t, e in err if t >= 8.0 - 1e-9]
            last_out = max([t for t, e in err if t >= 9.0 and e > 0.05], default=9.0)
            mx = max(win)
            diverged = "yes" if mx > 5.0 or not math.isfinite(mx) else "no"
            print(f"| {ang} | {wind} | {c} | {mx:.4f} | {last_out - 9.0:.2f} | {win[-1]:.4f} "
                  f"| {saturated(d)} | {saturated(d, 12.0)} | {diverged} |")
PY
