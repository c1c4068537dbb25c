#!/usr/bin/env bash
# Real time at 1 kHz over the pty, measured back to back as the machine is ("idle") and
# with a compiler load beside it ("loaded": JOBS loops of `c++ -O2` compiling a
# translation unit that includes <regex>, like a `make -j2`), for each poll mode and
# each --boost-kworkers setting (the pty's kernel workers at SCHED_FIFO or not).
# Prints, per case, the deadline misses, the total latency p50/p99, who the misses are
# attributed to, the wake-up sample and `uptime` (docs/link.md, "Figures").
#
#   scripts/rt_latency.sh [--duration S] [--modes "busy sleep"] [--boosts "auto"] [--jobs N]
#                         [--no-idle] [--extra "RUN ARGS"] [--rig PATH] [--out DIR]
#
# Defaults: 10 s per run (the hover scenario's duration), modes "busy sleep", boosts "auto",
# 2 compiler jobs, build/bin/nmpcm-rig, out runs/rt-latency-<time>. --no-idle: loaded cases
# only; --extra: more `nmpcm-rig run` arguments for every case. Needs python3 and a C++
# compiler (c++).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
duration=10
modes="busy sleep"
boosts="auto"
idle=1
extra=""
jobs=2
rig="$here/build/bin/nmpcm-rig"
out="runs/rt-latency-$(date -u +%Y%m%d-%H%M%S)"
while [ $# -gt 0 ]; do
  case "$1" in
    --duration) duration=$2; shift 2 ;;
    --modes) modes=$2; shift 2 ;;
    --boosts) boosts=$2; shift 2 ;;
    --no-idle) idle=0; shift ;;
    --extra) extra=$2; shift 2 ;;
    --jobs) jobs=$2; shift 2 ;;
    --rig) rig=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "rt_latency.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
[ -x "$rig" ] || { echo "rt_latency.sh: no rig at $rig (cmake --build build --target nmpcm-rig nmpcm-mcu-host)" >&2; exit 2; }
mkdir -p "$out"

load_pids=()
start_load() {
  local src="$out/load.cpp"
  cat > "$src" <<'EOF'
#include <iostream>
#include <map>
#include <regex>
#include <string>
#include <vector>
int main(int argc, char** argv) {
  std::map<std::string, std::vector<std::smatch>> m;
  std::regex r(argc > 1 ? argv[1] : "a+b*");
  std::string s(argc > 2 ? argv[2] : "aab");
  std::smatch x;
  if (std::regex_search(s, x, r)) m[s].push_back(x);
  std::cout << m.size() << "\n";
}
EOF
  for _ in $(seq "$jobs"); do
    ( while :; do c++ -O2 -std=c++17 -c "$src" -o /dev/null; done ) >/dev/null 2>&1 &
    load_pids+=($!)
  done
  sleep 3  # let the compilers get going
}
stop_load() {
  for p in "${load_pids[@]}"; do pkill -P "$p" 2>/dev/null || true; kill -- "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  load_pids=()
}
trap stop_load EXIT

summary() {  # dir case mode boost
  python3 - "$1" "$2" "$3" "$4" <<'EOF'
import json, sys
d, case, mode, boost = sys.argv[1:]
r = json.load(open(d + "/report.json"))
t = r["timing"]; l = t["latency_us"]["total"]; rt = r["realtime"]
c = t.get("deadline_miss_cause") or {}
w = (t["rt"].get("wakeup") or {}).get("latency_us") or {}
n = max(1, rt["frames"])
kb = rt.get("kworker_boost") or {}
print("%-7s %-6s boost %-4s (%s kworkers at FIFO %s)" % (case, mode, boost, kb.get("boosted", 0),
      kb.get("priority", "-")))
print("        misses %5d / %d (%6.2f %%)  total p50 %5.0f us  p99 %6.0f us  "
      "cause %s (host %s, mcu %s)  wake-up p99 %s us  poll %s" % (
      t["deadline_misses"], rt["frames"], 100.0 * t["deadline_misses"] / n,
      l["p50"] or -1, l["p99"] or -1, c.get("verdict"), c.get("host"), c.get("mcu"),
      "%.0f" % w["p99"] if w.get("p99") is not None else "-", t["rt"]["poll"]["mode"]))
EOF
}

run_case() {  # case mode boost
  local dir="$out/$1-$2-boost-$3"
  local up
  up=$(uptime)
  "$rig" run --scenario hover --controller nmpc-pid --mcu pty --mode realtime \
    --control-rate 1000 --duration "$duration" --poll "$2" --boost-kworkers "$3" $extra -q --out "$dir" > "$dir.txt" 2>&1 ||
    { echo "$1 $2: the run failed (see $dir.txt)"; return; }
  summary "$dir" "$1" "$2" "$3"
  echo "        uptime before: $up"
}

echo "rt_latency.sh: $duration s at 1 kHz over pty per case, modes: $modes, boosts: $boosts," \
  "load: $jobs compiler loop(s)"
for mode in $modes; do
  for boost in $boosts; do
    [ "$idle" = 1 ] && run_case idle "$mode" "$boost"
    start_load
    run_case loaded "$mode" "$boost"
    stop_load
  done
done
echo "runs in $out"
