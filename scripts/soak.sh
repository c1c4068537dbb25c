#!/usr/bin/env bash
# Soak: one long real-time session over the pty link (not in CI; a 20 s run is the
# ctest soak_short) with the resources of the rig and of its MCU child sampled
# from /proc every few seconds: resident memory (VmRSS) and open file descriptors.
#
#   scripts/soak.sh [--duration S] [--interval S] [--out DIR] [--warmup S] [-- EXTRA RIG ARGS]
#     --duration S   simulated = wall seconds of the session (default 3600)
#     --interval S   seconds between samples (default 5)
#     --warmup S     samples before this are not the baseline (default: 10 % of the
#                    duration, at most 60 s)
#     --out DIR      default build/soak/<UTC date>-<pid>
#   NMPCM_RIG=PATH   the nmpcm-rig executable (default build/bin/nmpcm-rig)
#   SOAK_RT=1        let the rig try SCHED_FIFO/mlockall (default: --no-rt-priority, so
#                    that `nice` applies on a shared machine)
#
# The session: `nmpcm-rig run --scenario paper-step --mcu pty --mode realtime
# --duration S` (the step, then S seconds of holding the new position).
# Writes OUT/samples.csv (t_s, rig_rss_kb, rig_fds, mcu_rss_kb, mcu_fds), OUT/summary.txt
# (per process: baseline (first sample after the warm-up) and last value, min, max, the
# least-squares slope per hour over the samples after the warm-up) and the run in OUT/run.
# Exit status: 1 if the rig failed, if either process's fd count grew (last > baseline),
# or if the MCU child's RSS grew by more than SOAK_MCU_RSS_KB (default 1024 kB; the
# firmware never allocates); 0 otherwise. The rig's RSS is reported, not judged: the
# session keeps every recorded event in memory for the report (growth ~ ticks).
set -uo pipefail
cd "$(dirname "$0")/.."
DURATION=3600
INTERVAL=5
WARMUP=""
OUT=""
EXTRA=()
while [ $# -gt 0 ]; do
  case "$1" in
    --duration) DURATION=$2; shift 2 ;;
    --interval) INTERVAL=$2; shift 2 ;;
    --warmup) WARMUP=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    --) shift; EXTRA=("$@"); break ;;
    -h|--help) sed -n '2,25p' "$0"; exit 0 ;;
    *) echo "soak.sh: unknown argument '$1' (--help)" >&2; exit 2 ;;
  esac
done
RIG=${NMPCM_RIG:-build/bin/nmpcm-rig}
if [ ! -x "$RIG" ]; then
  echo "soak.sh: $RIG not found (cmake --build build --target nmpcm-rig nmpcm-mcu-host)" >&2
  exit 2
fi
if [ -z "$WARMUP" ]; then
  WARMUP=$(awk -v d="$DURATION" 'BEGIN { w = d / 10; if (w > 60) w = 60; print w }')
fi
OUT=${OUT:-build/soak/$(date -u +%Y%m%d-%H%M%S)-$$}
mkdir -p "$OUT"
RT=(--no-rt-priority)
if [ "${SOAK_RT:-0}" = 1 ]; then RT=(); fi

rss_kb() { awk '/^VmRSS:/ { print $2 }' "/proc/$1/status" 2>/dev/null || echo ""; }
fd_count() { ls "/proc/$1/fd" 2>/dev/null | wc -l; }
mcu_child() {
  local c
  for c in $(pgrep -P "$1" 2>/dev/null); do
    if [ "$(cat "/proc/$c/comm" 2>/dev/null)" = "nmpcm-mcu-host" ]; then echo "$c"; return; fi
  done
}

echo "soak.sh: $DURATION s real-time paper-step over pty, a sample every $INTERVAL s, warm-up $WARMUP s -> $OUT"
"$RIG" run --scenario paper-step --mcu pty --mode realtime --duration "$DURATION" -q "${RT[@]}" \
  --out "$OUT/run" "${EXTRA[@]}" >"$OUT/rig_stdout.txt" 2>"$OUT/rig_stderr.txt" &
RIG_PID=$!
# Ctrl-C on the script stops the rig cleanly (it writes its log and report).
trap 'kill -INT $RIG_PID 2>/dev/null' INT TERM
echo "t_s,rig_rss_kb,rig_fds,mcu_rss_kb,mcu_fds" >"$OUT/samples.csv"
start=$(date +%s.%N)
while kill -0 "$RIG_PID" 2>/dev/null; do
  now=$(date +%s.%N)
  t=$(awk -v a="$start" -v b="$now" 'BEGIN { printf "%.1f", b - a }')
  mcu=$(mcu_child "$RIG_PID")
  r_rss=$(rss_kb "$RIG_PID"); r_fd=$(fd_count "$RIG_PID")
  m_rss=""; m_fd=""
  if [ -n "$mcu" ]; then m_rss=$(rss_kb "$mcu"); m_fd=$(fd_count "$mcu"); fi
  # A process that ended between the checks gives empty fields: not a sample.
  if [ -n "$r_rss" ] && [ -n "$m_rss" ]; then echo "$t,$r_rss,$r_fd,$m_rss,$m_fd" >>"$OUT/samples.csv"; fi
  sleep "$INTERVAL" &
  wait $! 2>/dev/null
done
wait "$RIG_PID"
rig_rc=$?
trap - INT TERM
elapsed=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.0f", b - a }')

awk -F, -v warm="$WARMUP" -v rig_rc="$rig_rc" -v elapsed="$elapsed" -v mcu_lim="${SOAK_MCU_RSS_KB:-1024}" '
  NR == 1 { next }
  { n_all++; t = $1 }
  t >= warm {
    n++
    for (c = 2; c <= 5; c++) {
      v = $c
      if (n == 1) { base[c] = v; mn[c] = v; mx[c] = v }
      if (v < mn[c]) mn[c] = v
      if (v > mx[c]) mx[c] = v
      last[c] = v
      sx[c] += t; sy[c] += v; sxx[c] += t * t; sxy[c] += t * v
    }
    tl = t
  }
  END {
    name[2] = "rig RSS [kB]"; name[3] = "rig open fds"; name[4] = "MCU child RSS [kB]"; name[5] = "MCU child open fds"
    printf "soak: %s s wall, %d samples (%d after the %s s warm-up), rig exit status %d\n", elapsed, n_all, n, warm, rig_rc
    if (n < 2) { print "FAIL: fewer than 2 samples after the warm-up"; exit 1 }
    fail = 0
    for (c = 2; c <= 5; c++) {
      d = n * sxx[c] - sx[c] * sx[c]
      slope = d > 0 ? (n * sxy[c] - sx[c] * sy[c]) / d * 3600 : 0
      printf "  %-20s baseline %8d  last %8d  (%+d)  min %8d  max %8d  slope %+.1f /h\n", name[c], base[c], last[c], last[c] - base[c], mn[c], mx[c], slope
    }
    if (rig_rc != 0) { print "FAIL: the rig exited with status " rig_rc; fail = 1 }
    if (last[3] > base[3]) { print "FAIL: the rig'\''s open file descriptors grew"; fail = 1 }
    if (last[5] > base[5]) { print "FAIL: the MCU child'\''s open file descriptors grew"; fail = 1 }
    if (last[4] - base[4] > mcu_lim) { printf "FAIL: the MCU child'\''s RSS grew by more than %d kB\n", mcu_lim; fail = 1 }
    if (!fail) print "PASS: no fd growth, MCU child RSS within " mcu_lim " kB"
    exit fail
  }' "$OUT/samples.csv" | tee "$OUT/summary.txt"
rc=${PIPESTATUS[0]}
if [ -f "$OUT/run/report.json" ]; then
  python3 - "$OUT/run/report.json" <<'EOF' | tee -a "$OUT/summary.txt"
import json, sys
r = json.load(open(sys.argv[1]))
rt = r.get("realtime", {})
fw = r.get("firmware", {})
print("  session: ok %s, %s s simulated in %s s, frames %s, commands %s, missing %s, late steps %s, "
      "firmware failsafe %s, sensor timeouts %s" % (r.get("ok"), r.get("duration_s"), r.get("wall_s"),
      rt.get("frames"), rt.get("commands"), rt.get("missing"), rt.get("late_steps"), fw.get("failsafe"),
      fw.get("sensor_timeouts")))
EOF
fi
ls -l "$OUT/run/run.lcm" 2>/dev/null | awk '{ printf "  log %s: %.1f MB\n", $NF, $5 / 1e6 }' | tee -a "$OUT/summary.txt"
exit "$rc"
