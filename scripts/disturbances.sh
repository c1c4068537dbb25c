#!/usr/bin/env bash
# The disturbance figures of docs/results.md ("Wind and gusts"): the scenarios wind-hold
# (1 N constant wind) and gust-in-wind (6 N gust for 1 s in a 1 N wind) with pid, nmpc-pid and
# nmpc-full, lockstep on the emulated MCU, zero delay, each with the truth estimator (as
# shipped) and with the EKF (the same scenario with "estimator": "ekf"). Prints a markdown
# table on stdout; the runs go to runs/disturbances/<scenario>-<estimator>-<controller>/.
#   scripts/disturbances.sh            # the table
#   scripts/disturbances.sh >> FILE    # what scripts/compare.sh does for docs/results.md
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${NMPCM_BUILD_DIR:-$root/build}"
rig="$build/bin/nmpcm-rig"
out="$root/runs/disturbances"
rm -rf "$out"
mkdir -p "$out"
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
    for c in pid nmpc-pid nmpc-full; do
      run="$out/$sc-$est-$c"
      "$rig" run --scenario "$file" --controller "$c" --delay zero --out "$run" -q >/dev/null
      "$rig" export "$run" --out "$run/csv" >/dev/null
    done
  done
done
python3 - "$out" <<'PY'
import csv, json, math, os, sys
out = sys.argv[1]
print("| scenario | estimator | controller | window [s] | max error [m] | final error [m] "
      "| back within 5 cm after the gust's end [s] | ticks flagged saturated | diverged |")
print("|---|---|---|---|---|---|---|---|---|")
for sc in ["wind-hold", "gust-in-wind"]:
    for est in ["truth", "ekf"]:
        for c in ["pid", "nmpc-pid", "nmpc-full"]:
            d = os.path.join(out, f"{sc}-{est}-{c}")
            r = json.load(open(os.path.join(d, "report.json")))
            w0, w1 = r["scoring"]["start_s"], r["scoring"]["end_s"]
            rows = list(csv.DictReader(open(os.path.join(d, "csv", "NMPCM_TRUTH.csv"))))
            t0 = int(rows[0]["utime"])
            err = []
            for row in rows:
                t = (int(row["utime"]) - t0) * 1e-6
                e = math.sqrt(sum((float(row[a]) - float(row[f"ref_pos_W_m_{i}"])) ** 2
                                  for i, a in enumerate("xyz")))
                err.append((t, e))
            win = [e for t, e in err if w0 - 1e-9 <= t <= w1 + 1e-9]
            back = "-"
            if sc == "gust-in-wind":
                g = json.load(open(os.path.join(os.path.dirname(out), "..", "sim", "scenarios",
                                                f"{sc}.json")))["disturbances"]["gusts"][0]
                t_end = g["t_s"] + g["duration_s"]
                last_out = max([t for t, e in err if t >= t_end and e > 0.05], default=t_end)
                back = f"{last_out - t_end:.2f}"
            sat = 0
            cmd = os.path.join(d, "csv", "NMPCM_COMMAND.csv")
            for row in csv.DictReader(open(cmd)):
                if int(row["flags"]) & 4:
                    sat += 1
            diverged = "yes" if max(win) > 5.0 or not math.isfinite(max(win)) else "no"
            print(f"| {sc} | {est} | {c} | {w0:.0f} - {w1:.0f} | {max(win):.4f} | {win[-1]:.4f} "
                  f"| {back} | {sat} | {diverged} |")
PY
