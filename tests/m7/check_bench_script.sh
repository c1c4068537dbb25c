#!/usr/bin/env bash
# scripts/bench_m7.sh --json on one configuration: exactly one JSON record with
# the keys docs/performance.md documents, and consistent numbers.
#   check_bench_script.sh BENCH_M7.sh BUILD_DIR
set -euo pipefail
script="$1" build="$2"
out="$("$script" --build-dir "$build" --horizon 4 --integrator-steps 5 --precision float --layout paper --json)"
echo "$out"
[ "$(grep -c '^{' <<<"$out")" -eq 1 ] || { echo "FAIL: expected one JSON line"; exit 1; }
for key in horizon integrator_steps precision instructions_p50 instructions_p99 instructions_max \
           qp_iterations_max ram_bytes stack_bytes flash_bytes cpi est_ms_p50; do
  grep -q "\"$key\": " <<<"$out" || { echo "FAIL: key $key missing"; exit 1; }
done
grep -q '"horizon": 4, "integrator_steps": 5, "precision": "float"' <<<"$out" || { echo "FAIL: wrong configuration"; exit 1; }
# The time estimate is instructions_p50 x 2.74 / 600 MHz.
python3 - "$out" <<'PY'
import json, sys
r = json.loads(sys.argv[1])
est = r["instructions_p50"] * 2.74 / 600e3
assert abs(est - r["est_ms_p50"]) < 1e-3, (est, r["est_ms_p50"])
assert r["instructions_p50"] <= r["instructions_p99"] <= r["instructions_max"]
assert 0 < r["ram_bytes"] <= 512 * 1024 and r["flash_bytes"] > 0
PY
echo PASS
