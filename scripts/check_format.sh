#!/usr/bin/env bash
# Checks that every tracked C/C++ source of the tree is formatted by clang-format (Debian's,
# with the .clang-format at the top); --fix rewrites the files that are not.
#   scripts/check_format.sh [--fix] [PATH...]     (default: the whole tree)
# Exit 0 when all are formatted, 1 when some are not (they are listed), 2 on a usage error.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
fix=0
paths=()
while [ $# -gt 0 ]; do
  case "$1" in
    --fix) fix=1; shift ;;
    -h|--help) sed -n '2,5p' "$0"; exit 0 ;;
    -*) echo "check_format.sh: unknown option $1" >&2; exit 2 ;;
    *) paths+=("$1"); shift ;;
  esac
done
fmt="$(command -v clang-format-14 || command -v clang-format || true)"
[ -n "$fmt" ] || { echo "check_format.sh: clang-format not installed (apt-get install clang-format)" >&2; exit 2; }
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  mapfile -t files < <(git ls-files --cached --others --exclude-standard -- "${paths[@]}" |
    grep -E '\.(c|h|cpp|hpp)$' | while read -r f; do [ -f "$f" ] && echo "$f"; done)
else
  mapfile -t files < <(find "${paths[@]:-.}" -path ./build -prune -o -type f \
    \( -name '*.c' -o -name '*.h' -o -name '*.cpp' -o -name '*.hpp' \) -print)
fi
[ ${#files[@]} -gt 0 ] || { echo "check_format.sh: no C/C++ files under ${paths[*]:-.}" >&2; exit 2; }
if [ "$fix" -eq 1 ]; then
  "$fmt" -i "${files[@]}"
  echo "check_format.sh: formatted ${#files[@]} files"
  exit 0
fi
# One clang-format process for all files; its diagnostics name the files that differ.
mapfile -t bad < <("$fmt" --dry-run --Werror "${files[@]}" 2>&1 |
  sed -n 's/^\([^:]*\):[0-9]*:[0-9]*: error: code should be clang-formatted.*/\1/p' | sort -u)
if [ ${#bad[@]} -gt 0 ]; then
  printf 'not clang-formatted: %s\n' "${bad[@]}"
  echo "check_format.sh: ${#bad[@]} of ${#files[@]} files need formatting (scripts/check_format.sh --fix)"
  exit 1
fi
echo "check_format.sh: ${#files[@]} files formatted"
