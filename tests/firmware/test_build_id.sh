#!/usr/bin/env bash
# cmake/nmpcm_build_id.cmake, as the nmpcm_build_id target runs it on every build: in a scratch
# git repository it writes the commit's `git describe` into the file, a new commit changes it,
# an edit adds -dirty, an unchanged tree leaves the file untouched (so nothing is rebuilt), and
# outside a git checkout the id is "unknown".
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
printf 'id=@NMPCM_GIT_DESCRIBE@\n' >"$tmp/in"
gen() { cmake -DSRC_DIR="$1" -DIN="$tmp/in" -DOUT="$tmp/out" -P "$root/cmake/nmpcm_build_id.cmake"; }
fail() { echo "FAIL: $*" >&2; exit 1; }
repo="$tmp/repo"
mkdir "$repo"
git -C "$repo" init -q
git -C "$repo" -c user.name=t -c user.email=t@t commit -q --allow-empty -m one
gen "$repo"
one="$(git -C "$repo" rev-parse --short=12 HEAD)"
[ "$(cat "$tmp/out")" = "id=$one" ] || fail "first commit: got '$(cat "$tmp/out")', want id=$one"
stamp="$(stat -c %Y.%N "$tmp/out")"
sleep 1
gen "$repo"
[ "$(stat -c %Y.%N "$tmp/out")" = "$stamp" ] || fail "an unchanged tree rewrote the file"
echo a >"$repo/f"
git -C "$repo" add f
git -C "$repo" -c user.name=t -c user.email=t@t commit -q -m two
gen "$repo"
two="$(git -C "$repo" rev-parse --short=12 HEAD)"
[ "$(cat "$tmp/out")" = "id=$two" ] || fail "second commit: got '$(cat "$tmp/out")', want id=$two"
echo b >"$repo/f"
gen "$repo"
[ "$(cat "$tmp/out")" = "id=$two-dirty" ] || fail "edited tree: got '$(cat "$tmp/out")'"
mkdir "$tmp/plain"
gen "$tmp/plain"
[ "$(cat "$tmp/out")" = "id=unknown" ] || fail "no git checkout: got '$(cat "$tmp/out")'"
echo "build id: $one -> $two -> $two-dirty -> unknown, unchanged tree not rewritten"
