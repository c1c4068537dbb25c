#!/usr/bin/env bash
# Runs every test: installs what is missing, builds the host and Cortex-M7 targets into
# build/ and runs all their tests (host, fuzz smoke, QEMU Cortex-M7), then builds only the
# unit tests under AddressSanitizer + UndefinedBehaviorSanitizer into build/asan (target
# nmpcm_unit_tests) and runs them again. Each tree's registered suites are checked against
# tests/expected_suites.txt (a missing suite fails the run). Ends with
# "N passed, N failed, N skipped". Extra arguments go to both ctest runs.
#   NMPCM_JOBS=N   parallel build and test jobs (default: the number of cores)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
nmpcm_install_packages

t_start=$(date +%s)
main="$NMPCM_ROOT/build"
asan="$NMPCM_ROOT/build/asan"
nmpcm_configure "$main"
nmpcm_build "$main"
nmpcm_configure "$asan" -DNMPCM_SANITIZE=ON -DNMPCM_BUILD_M7=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo
nmpcm_build "$asan" nmpcm_unit_tests
t_built=$(date +%s)

jobs="${NMPCM_JOBS:-$(nproc)}"
status=0
echo "[test] all tests (build/)"
(cd "$main" && ctest --output-on-failure -j "$jobs" --timeout 900 --output-junit ctest-main.xml "$@") \
  2>&1 | tee "$main/ctest-main.log" || status=1
echo "[test] unit tests under ASan+UBSan (build/asan)"
(cd "$asan" && ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --output-on-failure -j "$jobs" -L unit --timeout 900 --output-junit ctest-asan.xml "$@") \
  2>&1 | tee "$asan/ctest-asan.log" || status=1

# The suites each tree must have (a known list), and one closing line for both runs.
python3 "$NMPCM_ROOT/scripts/test_summary.py" --expected "$NMPCM_ROOT/tests/expected_suites.txt" \
  main="$main" asan="$asan" || status=1
echo "[test] build $((t_built - t_start)) s, tests $(( $(date +%s) - t_built )) s"
exit $status
