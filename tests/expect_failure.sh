#!/usr/bin/env bash
# Runs a command that must fail, and fail for the named reason:
#   expect_failure.sh REGEX CMD [ARGS...]
# Exit 0 only when CMD exits non-zero AND its output (stdout + stderr) matches the
# extended regular expression REGEX; a missing file, a crash or a pass all fail the test.
set -u
re="$1"; shift
out="$("$@" 2>&1)"
rc=$?
printf '%s\n' "$out"
if [ "$rc" -eq 0 ]; then
  echo "expect_failure: FAIL: '$*' exited 0; a failure matching '$re' was expected"
  exit 1
fi
if ! grep -E -q -- "$re" <<<"$out"; then
  echo "expect_failure: FAIL: '$*' exited $rc, but not for the expected reason ('$re')"
  exit 1
fi
echo "expect_failure: PASS: exit status $rc, output matches '$re'"
