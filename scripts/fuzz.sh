#!/usr/bin/env bash
# Long libFuzzer campaign on the protocol decoder (not in CI).
#
#   scripts/fuzz.sh [RUNS] [JOBS]     default RUNS=10000000 executions, JOBS=1
#   FUZZ_SECONDS=3600 scripts/fuzz.sh  also stop after that much time (default: no limit)
#
# Builds build/bin/fuzz_protocol_decoder (clang++ -fsanitize=fuzzer,address,undefined)
# if needed, regenerates the seed corpus, runs until RUNS executions (or a crash),
# then merges the inputs that add coverage into the committed corpus
# tests/protocol/corpus/ (review and commit them). Work files and crash reproducers land
# in build/fuzz/<date>-<pid>/ (artifacts/). Exit status: libFuzzer's (0 = no crash).
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-10000000}
JOBS=${2:-1}
BUILD=${BUILD_DIR:-build}
if [ ! -f "$BUILD/build.ninja" ]; then
  cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DNMPCM_BUILD_M7=OFF
fi
cmake --build "$BUILD" --target fuzz_protocol_decoder protocol_gen_corpus -j2
FUZZ=$BUILD/bin/fuzz_protocol_decoder
# One work dir per campaign, so two campaigns never share (or delete) each other's.
WORK=$BUILD/fuzz/$(date +%Y%m%d-%H%M%S)-$$
mkdir -p "$WORK/gen" "$WORK/new" "$WORK/artifacts"
"$BUILD/bin/protocol_gen_corpus" "$WORK/gen" >/dev/null
TIME_LIMIT=()
if [ -n "${FUZZ_SECONDS:-}" ]; then TIME_LIMIT=(-max_total_time="$FUZZ_SECONDS"); fi
echo "fuzz.sh: $RUNS executions${FUZZ_SECONDS:+ or $FUZZ_SECONDS s}, $JOBS job(s), corpus tests/protocol/corpus + generated seeds"
start=$(date +%s)
set +e
if [ "$JOBS" -gt 1 ]; then
  # -runs counts per job: split the budget.
  "$FUZZ" -runs=$((RUNS / JOBS)) "${TIME_LIMIT[@]}" -jobs="$JOBS" -workers="$JOBS" -timeout=5 \
    -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$WORK/artifacts/" \
    "$WORK/new" "$WORK/gen" tests/protocol/corpus
else
  "$FUZZ" -runs="$RUNS" "${TIME_LIMIT[@]}" -timeout=5 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$WORK/artifacts/" "$WORK/new" "$WORK/gen" tests/protocol/corpus
fi
rc=$?
set -e
echo "fuzz.sh: exit $rc after $(( $(date +%s) - start )) s"
if [ "$rc" -eq 0 ]; then
  "$FUZZ" -merge=1 tests/protocol/corpus "$WORK/new" "$WORK/gen" 2>&1 | grep -E "MERGE-OUTER: [0-9]+ new" || true
  echo "fuzz.sh: corpus tests/protocol/corpus now has $(ls tests/protocol/corpus | wc -l) inputs"
else
  echo "fuzz.sh: crash reproducers in $WORK/artifacts/ (rerun: $FUZZ FILE)"
fi
exit "$rc"
