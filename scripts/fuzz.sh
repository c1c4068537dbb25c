#!/usr/bin/env bash
# Long libFuzzer campaigns (not in CI; ./scripts/test.sh has the bounded runs, label fuzz).
# Run ./scripts/fuzz.sh --help for the options. docs/reliability.md records the results.
set -euo pipefail
cd "$(dirname "$0")/.."

usage() {
  cat <<'EOF'
Usage: scripts/fuzz.sh [OPTIONS] [TARGET...]

Runs libFuzzer campaigns, one target after the other. TARGET (default: all):
  decoder   fuzz_protocol_decoder: the protocol Decoder on hostile bytes in chunks
            (corpus tests/protocol/corpus)
  app       fuzz_app: a real firmware App fed through its Board's read path, raw bytes
            or messages framed by the protocol's encoder (corpus tests/fuzz/corpus/app)
  all       both

Options:
  -n, --runs N      executions per target (default 10000000)
  -t, --time S      also stop each target after S seconds (default: no time bound)
  -s, --segment N   executions per libFuzzer process (default 1000000); progress is
                    printed after each segment, the work corpus carries over
  -b, --build DIR   build directory (default build, or $BUILD_DIR); configured if needed
      --no-merge    do not merge new coverage into the committed corpus
  -h, --help        this text

Each target is built (clang++ -fsanitize=fuzzer,address,undefined -fno-sanitize-recover),
its seed corpus generated, then run until N executions, S seconds or the first crash.
Progress: executions so far, exec/s, coverage (cov = edges, ft = features), corpus size,
crashes. Work files: DIR/fuzz/<date>-<pid>/<target>/ (libFuzzer logs, new inputs; crash,
timeout and OOM reproducers in artifacts/, rerun one with: BIN FILE). Without a crash, the
inputs that add coverage are merged (-merge=1) into the committed corpus: review and
commit them.

Ctrl-C stops the campaign: the running segment's executions are counted, the summary is
printed (marked interrupted), nothing is merged, exit status 130.

Exit status: 0 when no target crashed, 1 when one did (or timed out / ran out of memory),
2 on a usage error, 130 when interrupted.
EOF
}

RUNS=10000000
TIME=0
SEGMENT=1000000
BUILD=${BUILD_DIR:-build}
MERGE=1
TARGETS=()
while [ $# -gt 0 ]; do
  case "$1" in
    -n | --runs) RUNS=${2:?}; shift 2 ;;
    -t | --time) TIME=${2:?}; shift 2 ;;
    -s | --segment) SEGMENT=${2:?}; shift 2 ;;
    -b | --build) BUILD=${2:?}; shift 2 ;;
    --no-merge) MERGE=0; shift ;;
    -h | --help) usage; exit 0 ;;
    decoder | app) TARGETS+=("$1"); shift ;;
    all) TARGETS+=(decoder app); shift ;;
    *) echo "fuzz.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
for v in "$RUNS" "$TIME" "$SEGMENT"; do
  [[ "$v" =~ ^[0-9]+$ ]] || { echo "fuzz.sh: '$v' is not a non-negative integer" >&2; exit 2; }
done
[ "$RUNS" -gt 0 ] && [ "$SEGMENT" -gt 0 ] || { echo "fuzz.sh: --runs and --segment must be > 0" >&2; exit 2; }
[ ${#TARGETS[@]} -gt 0 ] || TARGETS=(decoder app)

# Per target: binary, build targets, seed generator, committed corpus, libFuzzer flags.
target_bin() { case "$1" in decoder) echo fuzz_protocol_decoder ;; app) echo fuzz_app ;; esac; }
target_gen() { case "$1" in decoder) echo protocol_gen_corpus ;; app) echo fuzz_app_gen_corpus ;; esac; }
target_corpus() { case "$1" in decoder) echo tests/protocol/corpus ;; app) echo tests/fuzz/corpus/app ;; esac; }
target_flags() { case "$1" in decoder) echo "-timeout=5" ;; app) echo "-timeout=10 -max_len=4096" ;; esac; }

if [ ! -f "$BUILD/build.ninja" ]; then
  cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DNMPCM_BUILD_M7=OFF
fi
build_targets=()
for t in "${TARGETS[@]}"; do build_targets+=("$(target_bin "$t")" "$(target_gen "$t")"); done
cmake --build "$BUILD" --target "${build_targets[@]}" -j2

WORK_ROOT=$BUILD/fuzz/$(date -u +%Y%m%dT%H%M%SZ)-$$
mkdir -p "$WORK_ROOT"
echo "fuzz.sh: targets ${TARGETS[*]}; $RUNS executions each$([ "$TIME" -gt 0 ] && echo ", at most $TIME s each"); work dir $WORK_ROOT"
echo "fuzz.sh: machine $(uname -n), $(nproc) CPU(s), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//'), load $(cut -d' ' -f1-3 /proc/loadavg)"

# Value of "stat::NAME: V" in a libFuzzer log (0 if absent).
stat_of() { sed -n "s/^stat::$2: *\([0-9]*\).*/\1/p" "$1" | tail -1 | grep . || echo 0; }

status=0
summary=()
interrupted=0
trap 'interrupted=1' INT TERM
for t in "${TARGETS[@]}"; do
  bin=$BUILD/bin/$(target_bin "$t")
  corpus=$(target_corpus "$t")
  work=$WORK_ROOT/$t
  mkdir -p "$work/new" "$work/gen" "$work/artifacts" "$corpus"
  "$BUILD/bin/$(target_gen "$t")" "$work/gen" >/dev/null
  # shellcheck disable=SC2206
  flags=($(target_flags "$t"))
  total=0 seg=0 crashed=0 cov=0 ft=0 corp=0 rss=0
  start=$(date +%s)
  echo "[$t] $bin, seeds: $corpus ($(ls "$corpus" | wc -l) inputs) + $(ls "$work/gen" | wc -l) generated"
  while [ "$total" -lt "$RUNS" ]; do
    elapsed=$(($(date +%s) - start))
    if [ "$TIME" -gt 0 ] && [ "$elapsed" -ge "$TIME" ]; then break; fi
    n=$((RUNS - total < SEGMENT ? RUNS - total : SEGMENT))
    tflag=()
    [ "$TIME" -gt 0 ] && tflag=(-max_total_time=$((TIME - elapsed)))
    seg=$((seg + 1))
    log=$work/segment-$seg.log
    set +e
    "$bin" -runs="$n" "${tflag[@]}" "${flags[@]}" -rss_limit_mb=2048 -print_final_stats=1 \
      -artifact_prefix="$work/artifacts/" "$work/new" "$work/gen" "$corpus" >"$log" 2>&1
    rc=$?
    set -e
    [ "$rc" -eq 72 ] && interrupted=1  # libFuzzer's exit code after SIGINT (stats printed)
    done_runs=$(stat_of "$log" number_of_executed_units)
    total=$((total + done_runs))
    last=$(grep -E '^#[0-9]+' "$log" | tail -1 || true)
    v=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last") && [ -n "$v" ] && cov=$v
    v=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last") && [ -n "$v" ] && ft=$v
    v=$(sed -n 's/.* corp: \([0-9]*\).*/\1/p' <<<"$last") && [ -n "$v" ] && corp=$v
    r=$(stat_of "$log" peak_rss_mb)
    [ "$r" -gt "$rss" ] && rss=$r
    elapsed=$(($(date +%s) - start))
    rate=$((elapsed > 0 ? total / elapsed : total))
    ncrash=$(find "$work/artifacts" -type f | wc -l)
    printf '[%s] segment %d: %d executions (%d.%02d M of %d.%02d M), %d exec/s, cov %s ft %s corp %s, %d s, crashes %d\n' \
      "$t" "$seg" "$total" $((total / 1000000)) $((total % 1000000 / 10000)) \
      $((RUNS / 1000000)) $((RUNS % 1000000 / 10000)) "$rate" "${cov:-?}" "${ft:-?}" "${corp:-?}" \
      "$elapsed" "$ncrash"
    if [ "$interrupted" -eq 1 ] && [ "$ncrash" -eq 0 ]; then
      echo "[$t] interrupted" >&2
      break
    fi
    if [ "$rc" -ne 0 ] || [ "$ncrash" -gt 0 ]; then
      crashed=1
      echo "[$t] libFuzzer exit $rc: crash, timeout or OOM; log $log" >&2
      grep -E '^==[0-9]+==ERROR|runtime error|^SUMMARY|Test unit written|deadly signal|timeout after|out-of-memory' "$log" | head -20 >&2 || true
      for f in "$work"/artifacts/*; do [ -f "$f" ] && echo "[$t] reproducer: $f (rerun: $bin $f)" >&2; done
      break
    fi
    [ "$done_runs" -gt 0 ] || break  # nothing ran (time bound reached inside libFuzzer)
  done
  elapsed=$(($(date +%s) - start))
  rate=$((elapsed > 0 ? total / elapsed : total))
  line=$(printf '%s: %d executions in %d s (%d exec/s), cov %s ft %s, corpus %s, peak RSS %d MB, crashes %d%s' \
    "$t" "$total" "$elapsed" "$rate" "${cov:-?}" "${ft:-?}" "${corp:-?}" "$rss" \
    "$(find "$work/artifacts" -type f | wc -l)" "$([ "$total" -lt "$RUNS" ] && [ "$crashed" -eq 0 ] && { [ "$interrupted" -eq 1 ] && echo " (interrupted before $RUNS)" || echo " (stopped by the time bound before $RUNS)"; })")
  summary+=("$line")
  echo "[$t] done: $line"
  if [ "$crashed" -ne 0 ]; then
    status=1
  elif [ "$interrupted" -eq 1 ]; then
    status=130
    break
  elif [ "$MERGE" -eq 1 ]; then
    before=$(ls "$corpus" | wc -l)
    # -use_counters=0: edge coverage only, not hit counts: keeps the committed corpus small.
    "$bin" -merge=1 -use_counters=0 "${flags[@]}" "$corpus" "$work/new" "$work/gen" >"$work/merge.log" 2>&1 || true
    echo "[$t] merged: $corpus $before -> $(ls "$corpus" | wc -l) inputs (review and commit)"
  fi
done
echo "fuzz.sh: summary ($(uname -n), $(date -u +%FT%TZ))"
for l in "${summary[@]}"; do echo "  $l"; done
exit "$status"
