#!/usr/bin/env bash
# Runs every test: installs what is missing, builds the host and Cortex-M7
# targets into build/, runs all tests (host, fuzz smoke, QEMU Cortex-M7), then
# rebuilds the host units under AddressSanitizer + UndefinedBehaviorSanitizer
# into build/asan and runs them again. Ends with "N passed, N failed".
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
nmpcm_install_packages

nmpcm_build "$NMPCM_ROOT/build"
nmpcm_build "$NMPCM_ROOT/build/asan" -DNMPCM_SANITIZE=ON -DNMPCM_BUILD_M7=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo

log_main="$NMPCM_ROOT/build/ctest-main.log"
log_asan="$NMPCM_ROOT/build/ctest-asan.log"
status=0
echo "[test] all tests (build/)"
(cd "$NMPCM_ROOT/build" && ctest --output-on-failure -j "${NMPCM_JOBS:-2}" --timeout 900 "$@") 2>&1 | tee "$log_main" || status=1
echo "[test] unit tests under ASan+UBSan (build/asan)"
(cd "$NMPCM_ROOT/build/asan" && ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --output-on-failure -j "${NMPCM_JOBS:-2}" -L unit --timeout 900 "$@") 2>&1 | tee "$log_asan" || status=1

# One closing line for both runs, from ctest's own summaries.
summarise() {
  sed -n 's/.*tests passed, \([0-9]*\) tests\{0,1\} failed out of \([0-9]*\).*/\1 \2/p' "$1" | tail -n 1
}
read -r f1 t1 <<<"$(summarise "$log_main")" || true
read -r f2 t2 <<<"$(summarise "$log_asan")" || true
f1=${f1:-0}; t1=${t1:-0}; f2=${f2:-0}; t2=${t2:-0}
failed=$((f1 + f2)); total=$((t1 + t2))
if [ "$total" -eq 0 ]; then echo "[test] no tests ran"; status=1; fi
if [ "$failed" -ne 0 ]; then status=1; fi
echo "$((total - failed)) passed, $failed failed"
exit $status
