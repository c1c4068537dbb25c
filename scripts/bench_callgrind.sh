#!/usr/bin/env bash
# Repeatable instruction counts of the NMPC's real-time iteration on the host:
# nmpcm-bench runs exactly K closed-loop RTIs of the paper step under callgrind, which
# collects only inside bench_prepare() and bench_feedback() (prepare + feedback, the
# firmware's per-tick work; the bench's timing calls are not counted). nmpcm-bench dumps the
# counters after each half (CALLGRIND_DUMP_STATS), so every RTI is counted on its own: the
# script prints the median, p99 and max over the K RTIs, for the whole RTI and per half.
#
#   scripts/bench_callgrind.sh [N] [integrator_steps] [K] [float|double] [paper|full]
#   defaults:                   10  5                  200  float          paper
# Env: NMPCM_BENCH (path of nmpcm-bench; default build/bin/nmpcm-bench, built here on demand:
# no test needs it, so the default build leaves it out).
set -euo pipefail
N=${1:-10}
S=${2:-5}
K=${3:-200}
P=${4:-float}
L=${5:-paper}
here=$(cd "$(dirname "$0")/.." && pwd)
bench=${NMPCM_BENCH:-$here/build/bin/nmpcm-bench}
command -v valgrind >/dev/null || { echo "valgrind not installed" >&2; exit 1; }
if [ -z "${NMPCM_BENCH:-}" ]; then
  [ -f "$here/build/build.ninja" ] || { echo "no build/ yet: run ./scripts/test.sh or ./scripts/run.sh first" >&2; exit 1; }
  cmake --build "$here/build" --target nmpcm-bench >&2
fi
[ -x "$bench" ] || { echo "no $bench: build the nmpcm-bench target first" >&2; exit 1; }
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
valgrind --tool=callgrind --toggle-collect='*bench_prepare*' --toggle-collect='*bench_feedback*' \
  --callgrind-out-file="$out/cg.out" \
  "$bench" --horizon "$N" --integrator-steps "$S" --iterations "$K" --precision "$P" --layout "$L" \
  >"$out/stdout" 2>"$out/stderr" || { cat "$out/stderr" >&2; exit 1; }
# One dump per half RTI, in order: cg.out.1 (prepare 1), cg.out.2 (feedback 1), ...; the last
# file (cg.out, program end) holds nothing collected. Each dump's "totals:" is its count.
: >"$out/counts"
for ((i = 1; i <= 2 * K; ++i)); do
  f="$out/cg.out.$i"
  [ -f "$f" ] || { echo "missing callgrind dump $f (nmpcm-bench built without valgrind/callgrind.h?)" >&2; exit 1; }
  desc=$(awk '/^desc: Trigger: Client Request:/ {print $NF; exit}' "$f")
  tot=$(awk '/^(totals|summary):/ {print $2; exit}' "$f")
  echo "$desc ${tot:-0}" >>"$out/counts"
done
awk -v N="$N" -v S="$S" -v P="$P" -v L="$L" -v K="$K" '
  function stats(a, n, name,   i, j, t, med, p99) {
    for (i = 2; i <= n; ++i) { t = a[i]; for (j = i - 1; j >= 1 && a[j] > t; --j) a[j + 1] = a[j]; a[j + 1] = t }
    med = (n % 2) ? a[(n + 1) / 2] : (a[n / 2] + a[n / 2 + 1]) / 2
    p99 = a[int(0.99 * n + 0.999999)]
    printf "  %-9s median %8d  p99 %8d  max %8d\n", name, med, p99, a[n]
  }
  $1 == "prepare" { np++; pr[np] = $2 }
  $1 == "feedback" { nf++; fb[nf] = $2; rt[nf] = pr[nf] + $2 }
  END {
    printf "N=%s integrator_steps=%s precision=%s layout=%s RTIs=%s\n", N, S, P, L, K
    print "instructions per RTI (callgrind, over the closed-loop run):"
    stats(rt, nf, "RTI"); stats(pr, np, "prepare"); stats(fb, nf, "feedback")
  }' "$out/counts"
cat "$out/stdout"
