#!/usr/bin/env bash
# Repeatable instruction counts of the NMPC's real-time iteration on the host:
# nmpcm-bench runs exactly K closed-loop RTIs of the paper step under callgrind, which
# collects only inside rti_once() (prepare + feedback, the firmware's per-tick work).
#
#   scripts/bench_callgrind.sh [N] [integrator_steps] [K] [float|double] [paper|full]
#   defaults:                   10  5                  200  float          paper
# Env: NMPCM_BENCH (path of nmpcm-bench; default build/bin/nmpcm-bench).
set -euo pipefail
N=${1:-10}
S=${2:-5}
K=${3:-200}
P=${4:-float}
L=${5:-paper}
here=$(cd "$(dirname "$0")/.." && pwd)
bench=${NMPCM_BENCH:-$here/build/bin/nmpcm-bench}
command -v valgrind >/dev/null || { echo "valgrind not installed" >&2; exit 1; }
[ -x "$bench" ] || { echo "no $bench: build the nmpcm-bench target first" >&2; exit 1; }
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
valgrind --tool=callgrind --toggle-collect='*rti_once*' --callgrind-out-file="$out/cg.out" \
  "$bench" --horizon "$N" --integrator-steps "$S" --iterations "$K" --precision "$P" --layout "$L" \
  >"$out/stdout" 2>"$out/stderr" || { cat "$out/stderr" >&2; exit 1; }
total=$(callgrind_annotate "$out/cg.out" 2>/dev/null | awk '/PROGRAM TOTALS/ {gsub(",", "", $1); print $1; exit}')
[ -n "$total" ] || { echo "could not read callgrind totals" >&2; exit 1; }
# Split prepare / feedback: inclusive counts of the bench's two non-inlined wrappers.
incl=$(callgrind_annotate --inclusive=yes "$out/cg.out" 2>/dev/null)
prep=$(echo "$incl" | awk '/bench_prepare</ {gsub(",", "", $1); print $1; exit}')
fb=$(echo "$incl" | awk '/bench_feedback</ {gsub(",", "", $1); print $1; exit}')
echo "N=$N integrator_steps=$S precision=$P layout=$L RTIs=$K"
echo "instructions per RTI (prepare + feedback): $((total / K))"
[ -n "$prep" ] && echo "  prepare:  $((prep / K))"
[ -n "$fb" ] && echo "  feedback: $((fb / K))"
cat "$out/stdout"
