#!/usr/bin/env bash
# The comparison table: runs the paper's step (paper-step, lockstep, zero delay,
# emulated MCU) with every controller -- pid, nmpc-pid, nmpc-full, and the
# IPOPT baseline nmpc-ipopt when the build has it -- and the disturbance tables of
# scripts/disturbances.sh, and writes them into docs/results.md's generated blocks
# (<!-- generated: NAME --> ... <!-- end: NAME -->; the prose around them is kept), then the
# overlay plots of all controllers (runs/compare/report/) and docs/results-position.png.
# The runs themselves go to runs/compare/<controller>/ and runs/disturbances/.
# Extra arguments go to `nmpcm-rig compare` (see `build/bin/nmpcm-rig compare --help`).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
nmpcm_install_packages
build="${NMPCM_BUILD_DIR:-$NMPCM_ROOT/build}"
if [ ! -f "$build/build.ninja" ]; then
  echo "[compare] configuring $build"
  cmake -S "$NMPCM_ROOT" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
echo "[compare] building nmpcm-rig"
cmake --build "$build" --target nmpcm-rig -j "${NMPCM_JOBS:-$(nproc)}" >/dev/null || \
  cmake --build "$build" --target nmpcm-rig -j "${NMPCM_JOBS:-$(nproc)}"
cd "$NMPCM_ROOT"
rm -rf runs/compare
mkdir -p runs/compare
"$build/bin/nmpcm-rig" compare --scenario paper-step --delay zero --out runs/compare \
  --results runs/compare/results-table.md "$@"
runs=()
for d in runs/compare/*/; do [ -f "$d/run.lcm" ] && runs+=("${d%/}"); done
"$build/bin/nmpcm-rig" report "${runs[@]}" --out runs/compare/report >/dev/null
cp runs/compare/report/position.png docs/results-position.png
"$(dirname "${BASH_SOURCE[0]}")/disturbances.sh" >runs/compare/disturbances.md
# docs/results.md keeps its prose; only the blocks between <!-- generated: NAME --> and
# <!-- end: NAME --> are replaced: the comparison table, and the two disturbance tables
# (disturbances.sh prints them separated by one blank line).
python3 - docs/results.md runs/compare/results-table.md runs/compare/disturbances.md <<'PY'
import sys

doc_path, table_path, dist_path = sys.argv[1:]
doc = open(doc_path).read()
dist = open(dist_path).read().strip("\n").split("\n\n")
if len(dist) != 2:
    sys.exit(f"[compare] {dist_path}: expected two tables, got {len(dist)} blocks")
blocks = {
    "nmpcm-rig compare": open(table_path).read().strip("\n"),
    "disturbances.sh wind and gust": dist[0],
    "disturbances.sh any direction": dist[1],
}
for name, text in blocks.items():
    begin, end = f"<!-- generated: {name} -->", f"<!-- end: {name} -->"
    i, j = doc.find(begin), doc.find(end)
    if i < 0 or j < i:
        sys.exit(f"[compare] {doc_path}: no block '{begin}' ... '{end}' to replace")
    doc = doc[: i + len(begin)] + "\n" + text + "\n" + doc[j:]
open(doc_path, "w").write(doc)
PY
echo "[compare] docs/results.md (its generated blocks), docs/results-position.png"
