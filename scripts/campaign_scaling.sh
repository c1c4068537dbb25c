#!/usr/bin/env bash
# The campaign --jobs scaling figure (docs/campaigns.md): runs the 200-run campaign
# sim/campaigns/throughput-200.json with --jobs 1 and then --jobs 2, back to back, PAIRS times
# (default 2: 1 2 1 2), each timed whole (expansion, runs with their log checks, summary and
# plots); prints the machine load (uptime) before each, both times, the ratio of each pair and
# of the sums, the same for the run phase alone (the campaign's "N runs in T s": without the
# expansion, summary and plots), the rig's memory, CPU and page faults per run process (wait4,
# from campaign.json), and the CPU time of each whole campaign (user + system, the runs and the
# plot script included) split into the runs' and the rest (expansion, bookkeeping, summary,
# plots), and per phase (the campaign's `campaign: phases` line: wall time, the campaign
# process's CPU and its children's: the workers with their runs, the plot script); from these,
# the bounds the CPU time sets on the ratio on an otherwise idle machine:
# at least CPU(--jobs 2) / 2 / CPU(--jobs 1) (everything in parallel), at most
# (rest + runs(--jobs 2) / 2) / CPU(--jobs 1) (the rest all serial; with --jobs 2 the
# workers, the campaign's bookkeeping and the plot script's imports run beside the runs), and
# the estimate (S + (CPU(--jobs 2) - S) / 2) / CPU(--jobs 1), S the --jobs 2 campaign's time
# outside its run phase (its phases line). These hold on a loaded machine too (S less so),
# where the wall-clock ratio measures the scheduler's share.
#
#   scripts/campaign_scaling.sh [--pairs N] [--spec SPEC.json] [--limit N] [--rig PATH] [--out DIR]
#
# About half a minute per pair on a 2-core machine (20 s quiet). Exit 0 when every campaign passed its
# gates.
set -euo pipefail
cd "$(dirname "$0")/.."

pairs=2
spec=sim/campaigns/throughput-200.json
rig=${NMPCM_RIG:-build/bin/nmpcm-rig}
out=${TMPDIR:-/tmp}/nmpcm-campaign-scaling
limit=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --pairs) pairs=$2; shift 2 ;;
    --spec) spec=$2; shift 2 ;;
    --rig) rig=$2; shift 2 ;;
    --limit) limit=(--limit "$2"); shift 2 ;;
    --out) out=$2; shift 2 ;;
    -h|--help) sed -n '2,23p' "$0"; exit 0 ;;
    *) echo "campaign_scaling.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
[[ -x "$rig" ]] || { echo "campaign_scaling.sh: no rig at $rig (build nmpcm-rig, or --rig)" >&2; exit 2; }

status=0
declare -a t1 t2 r1 r2 c1 c2 u1 u2 z2
# One campaign into a fresh folder; prints its wall time [s]; its CPU time (user + system of
# the campaign and all its children) goes to $dir.cpu.
run_one() {
  local jobs=$1 dir=$2 start end
  rm -rf "$dir"
  start=$(date +%s.%N)
  local TIMEFORMAT='%U %S'
  if ! { time "$rig" campaign "$spec" --out "$dir" --jobs "$jobs" "${limit[@]}" > "$dir.out" \
      2> "$dir.err"; } 2> "$dir.time"; then
    echo "campaign_scaling.sh: --jobs $jobs failed its gates or did not run: $dir.out, $dir.err" >&2
    status=1
  fi
  end=$(date +%s.%N)
  awk '{ print $1 + $2 }' "$dir.time" > "$dir.cpu"
  echo "$end - $start" | bc -l
}
# The rig's resources over a campaign's runs (campaign.json).
resources() {
  python3 - "$1/campaign.json" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
r = s["resources"]
m, w, c = r["max_rss_kb"], r["run_wall_s"], r["run_cpu_s"]
f = r.get("minor_faults", {}).get("p50") or 0
print("%d runs, %d passed; rig max RSS per run p50 %.1f MB, max %.1f MB; run wall p50 %.3f s, "
      "CPU p50 %.1f ms, minor page faults p50 %d" % (s["totals"]["runs"], s["totals"]["passed"],
                                                   m["p50"] / 1024, m["max"] / 1024, w["p50"],
                                                   1e3 * c["p50"], f))
EOF
}
# The CPU time of a campaign's runs (the sum over its runs, wait4) [s].
runs_cpu() {
  python3 - "$1/campaign.json" <<'EOF'
import json, sys
c = json.load(open(sys.argv[1]))["resources"]["run_cpu_s"]
print("%.3f" % (c["mean"] * c["n"]))
EOF
}

mkdir -p "$out"
echo "campaign_scaling.sh: $spec, $pairs pair(s), rig $rig, $(nproc) cores"
for ((p = 1; p <= pairs; ++p)); do
  for j in 1 2; do
    echo "  load before --jobs $j: $(uptime | sed 's/.*load average: //')"
    t=$(run_one "$j" "$out/j$j-$p")
    r=$(sed -n 's/^campaign: [0-9]* runs in \([0-9.]*\) s.*/\1/p' "$out/j$j-$p.err")
    printf '  pair %d --jobs %d: %.1f s (runs %.1f s); %s\n' "$p" "$j" "$t" "${r:-0}" \
      "$(resources "$out/j$j-$p")"
    c=$(cat "$out/j$j-$p.cpu")
    u=$(runs_cpu "$out/j$j-$p")
    printf '  pair %d --jobs %d CPU: %.2f s, of which the runs %.2f s, the rest %.2f s\n' "$p" "$j" \
      "$c" "$u" "$(echo "$c - $u" | bc -l)"
    sed -n 's/^campaign: phases \[s\]: /    phases [s, wall (CPU of the campaign + its children)]: /p' \
      "$out/j$j-$p.err"
    if [[ $j == 1 ]]; then
      t1[$p]=$t; r1[$p]=${r:-0}; c1[$p]=$c; u1[$p]=$u
    else
      t2[$p]=$t; r2[$p]=${r:-0}; c2[$p]=$c; u2[$p]=$u
      # The serial part of --jobs 2: all but its run phase (start CPU, plan, summary,
      # write+plots wall).
      z2[$p]=$(sed -n 's/^campaign: phases \[s\]: start (CPU \([0-9.]*\)), plan \([0-9.]*\) .*summary \([0-9.]*\) .*write+plots \([0-9.]*\) .*/\1 + \2 + \3 + \4/p' \
        "$out/j$j-$p.err" | bc -l)
      z2[$p]=${z2[$p]:-0}
    fi
  done
  printf '  pair %d ratio --jobs 2 / --jobs 1: %.3f (run phase %.3f); CPU bounds %.3f-%.3f; estimate %.3f (serial %.2f s)\n' "$p" \
    "$(echo "${t2[$p]} / ${t1[$p]}" | bc -l)" "$(echo "${r2[$p]} / ${r1[$p]}" | bc -l)" \
    "$(echo "${c2[$p]} / 2 / ${c1[$p]}" | bc -l)" \
    "$(echo "(${c1[$p]} - ${u1[$p]} + ${u2[$p]} / 2) / ${c1[$p]}" | bc -l)" \
    "$(echo "(${z2[$p]} + (${c2[$p]} - ${z2[$p]}) / 2) / ${c1[$p]}" | bc -l)" "${z2[$p]}"
done
s1=0; s2=0; q1=0; q2=0; k1=0; k2=0; v1=0; v2=0
for ((p = 1; p <= pairs; ++p)); do
  s1=$(echo "$s1 + ${t1[$p]}" | bc -l); s2=$(echo "$s2 + ${t2[$p]}" | bc -l)
  q1=$(echo "$q1 + ${r1[$p]}" | bc -l); q2=$(echo "$q2 + ${r2[$p]}" | bc -l)
  k1=$(echo "$k1 + ${c1[$p]}" | bc -l); k2=$(echo "$k2 + ${c2[$p]}" | bc -l)
  v1=$(echo "$v1 + ${u1[$p]}" | bc -l); v2=$(echo "$v2 + ${u2[$p]}" | bc -l)
done
printf 'jobs 1: %.1f s, jobs 2: %.1f s (sums over %d pairs); ratio %.3f (target <= 0.55); run phase %.3f\n' \
  "$s1" "$s2" "$pairs" "$(echo "$s2 / $s1" | bc -l)" "$(echo "$q2 / $q1" | bc -l)"
printf 'CPU: jobs 1: %.2f s (runs %.2f s), jobs 2: %.2f s (runs %.2f s); runs jobs 2 / jobs 1 %.3f; ratio bounds %.3f-%.3f\n' \
  "$k1" "$v1" "$k2" "$v2" "$(echo "$v2 / $v1" | bc -l)" "$(echo "$k2 / 2 / $k1" | bc -l)" \
  "$(echo "($k1 - $v1 + $v2 / 2) / $k1" | bc -l)"
exit $status
