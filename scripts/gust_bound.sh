#!/usr/bin/env bash
# The gust-rejection limit of docs/results.md ("Wind and gusts"): IPOPT's minimum of the
# largest deviation over a gust and the 3 s after it on the paper's model and input bounds
# (host/ipopt gust_bound.hpp), for 2-8 N gusts along +x (0 deg) and the diagonal (45 deg),
# with and without a 1 N wind along +x, the gust known from its onset or one control period
# later, its end known in advance or not. Prints a markdown table (a few minutes).
#   scripts/gust_bound.sh                 # the table
#   scripts/gust_bound.sh --forces 6      # arguments go to nmpcm-gust-bound
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${NMPCM_BUILD_DIR:-$root/build}"
cmake --build "$build" --target nmpcm-gust-bound >/dev/null
exec "$build/bin/nmpcm-gust-bound" "$@"
