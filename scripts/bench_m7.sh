#!/usr/bin/env bash
# Closed-loop NMPC real-time iterations on the emulated Cortex-M7: runs the
# benchmark images nmpcm-m7-bench-N<N>-S<steps>-<precision>[-full].elf under
#   qemu-system-arm -M mps2-an500 -cpu cortex-m7 -icount shift=0
# (one virtual ns per executed instruction, so the images' timer counts
# instructions) and prints one row per image: instructions per RTI (feedback
# phase, preparation phase, total: mean/p50/p99/max), QP iterations, measured
# stack high-water mark, static RAM (.data+.bss) and flash (.text+.data) from
# arm-none-eabi-size, and the total converted to milliseconds at --mhz with a
# stated cycles-per-instruction figure (--cpi).
#
# CPI default 2.74: the paper's own calibration (its ACADO code ran 1.226 M
# instructions per RTI at N = 10 against its measured 5.6 ms on the Teensy 4.1
# at 600 MHz; double precision). Float code and other code can have another
# CPI on the real core (dual issue, caches/TCM, FPU latencies): the time column
# is an estimate, the instruction counts are the measurement.
#
# Usage: scripts/bench_m7.sh [--build-dir DIR] [--horizon N] [--integrator-steps S]
#          [--precision float|double] [--layout paper|full] [--cpi X] [--mhz F] [--json]
# The selected images are built here on demand in the cross build (build/m7, configured by
# the host build); the set is NMPCM_M7_BENCH_CONFIGS in firmware/boards/qemu_m7/CMakeLists.txt.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$root/build"
horizon="" steps="" precision="" layout="" json=0
cpi="2.74" mhz="600"
timeout_s="${NMPCM_QEMU_TIMEOUT_S:-300}"
while [ $# -gt 0 ]; do
  case "$1" in
    --build-dir) build="$2"; shift 2 ;;
    --horizon) horizon="$2"; shift 2 ;;
    --integrator-steps) steps="$2"; shift 2 ;;
    --precision) precision="$2"; shift 2 ;;
    --layout) layout="$2"; shift 2 ;;
    --cpi) cpi="$2"; shift 2 ;;
    --mhz) mhz="$2"; shift 2 ;;
    --json) json=1; shift ;;
    -h|--help) sed -n '2,22p' "$0"; exit 0 ;;
    *) echo "bench_m7.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done

bin="$build/m7/bin"
list="$build/m7/bench-images.txt"
if [ ! -f "$list" ]; then
  echo "bench_m7.sh: no $list; configure and build first: ./scripts/test.sh, or" \
       "cmake --build $build --target firmware_m7" >&2
  exit 2
fi

# Images matching the filters, in sweep order: float before double, NMPC-PID
# before full state, the horizon sweep at 5 steps, then the step sweep.
mapfile -t names < <(
  while read -r name n s p l; do
    [ -n "$name" ] || continue
    [ -n "$horizon" ] && [ "$horizon" != "$n" ] && continue
    [ -n "$steps" ] && [ "$steps" != "$s" ] && continue
    [ -n "$precision" ] && [ "$precision" != "$p" ] && continue
    [ -n "$layout" ] && [ "$layout" != "$l" ] && continue
    grp=1; [ "$s" = 5 ] && grp=0
    printf '%s %s %d %02d %02d %s\n' "$p" "$l" "$grp" "$s" "$n" "$name"
  done <"$list" | sort -k1,1r -k2,2r -k3,3n -k4,4n -k5,5n | awk '{print $6}')
images=()
if [ ${#names[@]} -gt 0 ]; then
  # Only the images the tests run are part of the default build: build the others now
  # (incremental; quiet unless it fails).
  if ! blog="$(cmake --build "$build/m7" --target "${names[@]}" 2>&1)"; then
    echo "$blog" >&2
    echo "bench_m7.sh: building ${names[*]} failed" >&2
    exit 1
  fi
  for name in "${names[@]}"; do images+=("$bin/$name.elf"); done
fi
if [ ${#images[@]} -eq 0 ]; then
  echo "bench_m7.sh: no benchmark image matches; add the configuration to" \
       "NMPCM_M7_BENCH_CONFIGS (firmware/boards/qemu_m7/CMakeLists.txt) and rebuild" >&2
  exit 2
fi

if [ "$json" -eq 0 ]; then
  printf '# Cortex-M7 (QEMU mps2-an500, -icount shift=0): instructions per RTI, closed loop, paper step, 500 ticks\n'
  printf '# time = total instructions x %s CPI / %s MHz (estimate; see docs/performance.md)\n' "$cpi" "$mhz"
  printf '%-6s %3s %2s %-6s | %9s %9s %9s | %9s %9s %9s | %9s %9s %9s %9s | %7s | %6s %4s | %8s %8s %8s\n' \
    prec N S layout fb_p50 fb_p99 fb_max prep_p50 prep_p99 prep_max tot_mean tot_p50 tot_p99 tot_max \
    ms_p50 qp_avg qpmx ram_B stack_B flash_B
fi

status=0
for img in "${images[@]}"; do
  out="$(timeout --kill-after=5 "$timeout_s" qemu-system-arm -M mps2-an500 -cpu cortex-m7 \
    -nographic -monitor none -serial none -semihosting-config enable=on,target=native \
    -icount shift=0 -kernel "$img" 2>&1)" || { echo "bench_m7.sh: $(basename "$img") failed:" >&2; echo "$out" >&2; status=1; continue; }
  line="$(grep '^BENCH ' <<<"$out" | tail -n 1)"
  if [ -z "$line" ]; then echo "bench_m7.sh: no BENCH line from $img" >&2; status=1; continue; fi
  read -r text data bss _ < <(arm-none-eabi-size -B "$img" | tail -n 1)
  ram=$((data + bss)); flash=$((text + data))
  awk -v line="$line" -v ram="$ram" -v flash="$flash" -v cpi="$cpi" -v mhz="$mhz" -v json="$json" '
    BEGIN {
      n = split(line, kv, " ")
      for (i = 2; i <= n; ++i) { split(kv[i], p, "="); v[p[1]] = p[2] }
      ms = v["total_p50"] * cpi / (mhz * 1000.0)
      if (json) {
        printf "{\"horizon\": %d, \"integrator_steps\": %d, \"precision\": \"%s\", \"layout\": \"%s\", \"ticks\": %d", \
          v["horizon"], v["integrator_steps"], v["precision"], v["layout"], v["ticks"]
        printf ", \"instructions_mean\": %d, \"instructions_p50\": %d, \"instructions_p99\": %d, \"instructions_max\": %d", \
          v["total_mean"], v["total_p50"], v["total_p99"], v["total_max"]
        split("feedback prepare", ph, " ")
        for (j = 1; j <= 2; ++j)
          printf ", \"%s_mean\": %d, \"%s_p50\": %d, \"%s_p99\": %d, \"%s_max\": %d", \
            ph[j], v[ph[j] "_mean"], ph[j], v[ph[j] "_p50"], ph[j], v[ph[j] "_p99"], ph[j], v[ph[j] "_max"]
        printf ", \"qp_iterations_mean\": %s, \"qp_iterations_max\": %d, \"not_optimal\": %d", \
          v["qp_iterations_mean"], v["qp_iterations_max"], v["not_optimal"]
        printf ", \"ram_bytes\": %d, \"stack_bytes\": %d, \"flash_bytes\": %d, \"nmpc_bytes\": %d", \
          ram, v["stack_bytes"], flash, v["nmpc_bytes"]
        printf ", \"cpi\": %s, \"mhz\": %s, \"est_ms_p50\": %.3f, \"final_error_m\": %s}\n", \
          cpi, mhz, ms, v["final_error_m"]
      } else {
        printf "%-6s %3d %2d %-6s | %9d %9d %9d | %9d %9d %9d | %9d %9d %9d %9d | %7.2f | %6s %4d | %8d %8d %8d\n", \
          v["precision"], v["horizon"], v["integrator_steps"], v["layout"], \
          v["feedback_p50"], v["feedback_p99"], v["feedback_max"], \
          v["prepare_p50"], v["prepare_p99"], v["prepare_max"], \
          v["total_mean"], v["total_p50"], v["total_p99"], v["total_max"], ms, \
          v["qp_iterations_mean"], v["qp_iterations_max"], ram, v["stack_bytes"], flash
      }
    }'
done
exit $status
