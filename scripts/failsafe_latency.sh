#!/usr/bin/env bash
# Failsafe latency after link loss, in MCU time: last valid SensorFrame -> safe motor
# command as the firmware measures it (Status.failsafe_us - Status.last_sensor_us),
# TRIALS trials per link (default 100), p50/p99/max printed per link, with the rig's
# probe bracket (`nmpcm-rig failsafe-latency`, docs/reliability.md).
#
#   scripts/failsafe_latency.sh [TRIALS] [OUT_DIR]
#   SENSOR_TIMEOUT_MS=N   Config.sensor_timeout_ms (default 0 = the firmware's 50 ms)
#   QEMU_IMAGE=PATH       also over qemu (the Cortex-M7 image, e.g. build-m7/bin/nmpcm-m7-firmware.elf)
#   NMPCM_RIG=PATH        the nmpcm-rig executable (default build/bin/nmpcm-rig)
#   RT=1                  pty/qemu with --rt-priority (SCHED_FIFO + pinning, if the host allows)
#
# Links: emulated (virtual MCU clock advanced 10 us per probe: exact), pty
# (nmpcm-mcu-host; its clock is the host's, probes every 250 us of wall time) and,
# with QEMU_IMAGE, qemu. Writes OUT_DIR/<link>.json (default build/failsafe_latency).
# Exit status 0 when every link ran (the bound is reported, not enforced here).
set -euo pipefail
cd "$(dirname "$0")/.."
TRIALS=${1:-100}
OUT=${2:-build/failsafe_latency}
RIG=${NMPCM_RIG:-build/bin/nmpcm-rig}
TMO=${SENSOR_TIMEOUT_MS:-0}
mkdir -p "$OUT"
run() {
  local name=$1
  shift
  echo "== $name"
  "$RIG" failsafe-latency --trials "$TRIALS" --sensor-timeout-ms "$TMO" --json "$OUT/$name.json" "$@"
}
run emulated --mcu emulated --probe-us 10
RTF=()
if [ "${RT:-0}" = 1 ]; then RTF=(--rt-priority); fi
run pty --mcu pty --probe-us 250 "${RTF[@]}"
if [ -n "${QEMU_IMAGE:-}" ]; then
  run qemu --mcu qemu --qemu-image "$QEMU_IMAGE" --probe-us 1000 "${RTF[@]}"
fi
echo "== summary (ms, MCU time; trials $TRIALS; load average $(cut -d' ' -f1-3 /proc/loadavg))"
python3 - "$OUT" <<'PY'
import glob, json, os, sys
print("| link | sensor timeout [ms] | trials | min | p50 | p99 | max | p99 <= 50 ms "
      "| probes: last armed p99 / max | probes: first safe sent p50 / p99 / max |")
print("|---|---|---|---|---|---|---|---|---|---|")
for f in sorted(glob.glob(os.path.join(sys.argv[1], "*.json"))):
    j = json.load(open(f))
    l, n, s = j["latency_ms"], j["not_yet_ms"], j["probe_safe_ms"]
    print("| %s | %d | %d | %.3f | %.3f | %.3f | %.3f | %s | %.3f / %.3f | %.3f / %.3f / %.3f |" % (
          j["mcu"], j["sensor_timeout_ms"], j["trials"], l["min"], l["p50"], l["p99"], l["max"],
          "yes" if j["p99_within_bound"] else "no", n["p99"], n["max"], s["p50"], s["p99"], s["max"]))
PY
