#!/usr/bin/env bash
# The gust-rejection limit of docs/results.md ("Wind and gusts", "The physical limit"): IPOPT's
# minimum of the largest deviation over a gust and the 3 s after it on the paper's model and
# input bounds (host/ipopt gust_bound.hpp): 6 N along +x with and without a 1 N wind along +x,
# the gust known from its onset or one control period later, its end known in advance or
# not; the same at 90 and 180 deg (mirror images: one limit, IPOPT's local optima differ) and
# at 90 deg across the wind; 90 and 180 deg two periods late with an unknown end (one period to
# detect the gust plus about the rig's 20 ms motor lag, which the paper's model does not have),
# with the shortest time back within 5 cm (to 0.05 s) while both the gust that ends and one that
# does not stay within a deviation cap of 1.10 m, 1.0 m and none; 45 deg so at 1.0 m;
# 6 N at 45 deg; 2, 4 and 8 N. Prints one markdown table (hours: each capped settling row is
# about 9 IPOPT solves of the two-branch problem; the 45 and 90 deg rows are the slow ones).
#   scripts/gust_bound.sh              # the table
#   scripts/gust_bound.sh ARGS...      # one nmpcm-gust-bound run with ARGS instead (see --help)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${NMPCM_BUILD_DIR:-$root/build}"
cmake --build "$build" --target nmpcm-gust-bound >/dev/null
bound="$build/bin/nmpcm-gust-bound"
if [ $# -gt 0 ]; then exec "$bound" "$@"; fi
# Every run goes on (a solve that does not converge is a row marked so); exit 1 if one did.
status=0
rows() { "$bound" "$@" | tail -n +3 || status=1; }
"$bound" --forces 6 --angles 0 --winds 0,1 --delays 0,1 --ends known || status=1
rows --forces 6 --angles 0 --winds 0,1 --delays 0,1 --ends unknown --no-settling
rows --forces 6 --angles 90,180 --winds 0 --delays 0,1 --no-settling
for cap in 1.10 1.0; do
  rows --forces 6 --angles 90,180 --winds 0 --delays 2 --ends unknown --cap "$cap" --resolution 0.05
done
rows --forces 6 --angles 90,180 --winds 0 --delays 2 --ends unknown --resolution 0.05
rows --forces 6 --angles 45 --winds 0 --delays 2 --ends unknown --cap 1.0 --resolution 0.05
rows --forces 6 --angles 90 --winds 1 --delays 0,1 --no-settling
rows --forces 6 --angles 45 --winds 0 --delays 0,1 --no-settling
rows --forces 2,4,8 --angles 0 --winds 0 --delays 0,1 --no-settling
exit "$status"
