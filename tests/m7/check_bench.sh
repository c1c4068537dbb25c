#!/usr/bin/env bash
# Runs one closed-loop RTI benchmark image on QEMU and checks that it completed
# with a sane result line (not the figures themselves):
#   exit status 0, one BENCH line, positive instruction counts with
#   p50 <= p99 <= max and feedback + preparation == total (means, within the
#   counter's 40-instruction quantum), the loop closed (final position error
#   below 0.5 m after the paper's 10 s step), finite inputs within the bounds,
#   a stack high-water mark inside the reserved stack, and the static RAM the
#   image reports equal to arm-none-eabi-size's .data+.bss.
#   check_bench.sh RUN_QEMU.sh IMAGE.elf
set -euo pipefail
run="$1" image="$2"
out="$("$run" "$image" 2>&1)" || { echo "$out"; echo "FAIL: image exited non-zero"; exit 1; }
echo "$out"
line="$(grep '^BENCH ' <<<"$out" || true)"
[ "$(grep -c '^BENCH ' <<<"$out")" -eq 1 ] || { echo "FAIL: expected one BENCH line"; exit 1; }
declare -A v
for kv in ${line#BENCH }; do v["${kv%%=*}"]="${kv#*=}"; done
fail() { echo "FAIL: $*"; exit 1; }
for phase in feedback prepare total; do
  for stat in mean p50 p99 max; do
    x="${v[${phase}_${stat}]:-}"
    [[ "$x" =~ ^[0-9]+$ ]] && [ "$x" -gt 0 ] || fail "${phase}_${stat}='$x' is not a positive count"
  done
  [ "${v[${phase}_p50]}" -le "${v[${phase}_p99]}" ] && [ "${v[${phase}_p99]}" -le "${v[${phase}_max]}" ] \
    || fail "$phase percentiles out of order"
done
sum=$((v[feedback_mean] + v[prepare_mean]))
diff=$((sum - v[total_mean])); diff=${diff#-}
[ "$diff" -le 80 ] || fail "feedback_mean + prepare_mean = $sum != total_mean ${v[total_mean]}"
[ "${v[finite]}" = 1 ] || fail "non-finite input"
awk -v e="${v[final_error_m]}" 'BEGIN { exit !(e >= 0 && e < 0.5) }' || fail "final error ${v[final_error_m]} m: loop did not close"
awk -v u="${v[max_u1_N]}" -v t="${v[max_torque_Nm]}" 'BEGIN { exit !(u <= 25.0001 && u >= 17.4999 && t <= 0.10001) }' \
  || fail "inputs outside the bounds (U1 ${v[max_u1_N]}, torque ${v[max_torque_Nm]})"
[ "${v[stack_bytes]}" -gt 0 ] && [ "${v[stack_bytes]}" -lt 32768 ] || fail "stack high-water ${v[stack_bytes]} B"
read -r text data bss _ < <(arm-none-eabi-size -B "$image" | tail -n 1)
[ "${v[static_ram_bytes]}" -eq $((data + bss)) ] || fail "static RAM ${v[static_ram_bytes]} != size's $((data + bss))"
echo "PASS"
