#!/usr/bin/env bash
# Instructions executed per function of a Cortex-M7 image under QEMU (mps2-an500, -icount
# shift=0): QEMU logs every translated block (-d in_asm: its instructions) and every block
# executed (-d exec,nochain: no chaining, so each execution is logged); the counts are summed
# per symbol as QEMU names it. The log streams through awk, nothing is stored.
set -euo pipefail

usage() {
  cat <<'EOF'
Usage: scripts/profile_m7.sh [OPTIONS] IMAGE.elf

Runs IMAGE (e.g. build/m7/bin/nmpcm-m7-bench-N10-S5-float.elf) once under
qemu-system-arm -M mps2-an500 -cpu cortex-m7 -icount shift=0 and prints the instructions
executed per function, most first, with the share of the total. A 500-tick bench image takes
about 2 minutes (the log is ~3 GB, streamed).

  -n, --top N        print the N largest functions (default 30)
  -b, --bytes B      stop reading the log after B bytes (e.g. 300000000: about the first
                     20 M instructions, the bench's step transient); default: the whole run
  -d, --divide K     divide every count by K (e.g. 500: per tick of a 500-tick bench image)
  -h, --help         this text

Exit status: 0 on success, 1 if QEMU or the image fails, 2 on a usage error.
EOF
}

top=30
bytes=0
divide=1
img=""
while [ $# -gt 0 ]; do
  case "$1" in
    -n|--top) top="${2:?--top needs a value}"; shift 2 ;;
    -b|--bytes) bytes="${2:?--bytes needs a value}"; shift 2 ;;
    -d|--divide) divide="${2:?--divide needs a value}"; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    -*) echo "profile_m7.sh: unknown option $1" >&2; usage >&2; exit 2 ;;
    *) [ -z "$img" ] || { echo "profile_m7.sh: one image only" >&2; exit 2; }; img="$1"; shift ;;
  esac
done
[ -n "$img" ] || { usage >&2; exit 2; }
for v in "$top" "$bytes" "$divide"; do
  [[ "$v" =~ ^[0-9]+$ ]] || { echo "profile_m7.sh: not a number: $v" >&2; exit 2; }
done
[ "$divide" -gt 0 ] || { echo "profile_m7.sh: --divide must be > 0" >&2; exit 2; }
[ -f "$img" ] || { echo "profile_m7.sh: no such image: $img" >&2; exit 1; }
command -v qemu-system-arm > /dev/null || { echo "profile_m7.sh: qemu-system-arm not found (apt-get install qemu-system-arm)" >&2; exit 1; }

limit() { if [ "$bytes" -gt 0 ]; then head -c "$bytes"; else cat; fi; }
# Function names demangled without their parameter lists where c++filt is there.
demangle() { if command -v c++filt > /dev/null; then c++filt -p; else cat; fi; }

echo "profile_m7.sh: $(basename "$img")$([ "$bytes" -gt 0 ] && echo ", first $bytes bytes of the log") ..." >&2
# With --bytes, head closes the pipe and QEMU ends on SIGPIPE: the status that counts is awk's.
set +o pipefail
qemu-system-arm -M mps2-an500 -cpu cortex-m7 -nographic -monitor none -serial none \
    -semihosting-config enable=on,target=native -icount shift=0 -kernel "$img" \
    -d in_asm,exec,nochain -D /dev/stdout 2> /dev/null | limit | awk -v top="$top" -v div="$divide" '
  # A translation ("IN: sym" then one line per instruction) is followed by the first execution
  # of its block ("Trace ...: HOSTPTR [...] sym"): that block has n instructions.
  /^IN: / { inblk = 1; n = 0; next }
  inblk && /^0x[0-9a-f]+:/ { n++; next }
  /^Trace / {
    h = $3; s = $NF
    if (inblk) { size[h] = n; inblk = 0 }
    c[s] += size[h]; total += size[h]; next
  }
  END {
    if (total == 0) { print "profile_m7.sh: no executed blocks in the log" > "/dev/stderr"; exit 1 }
    k = 0
    for (f in c) { names[++k] = f }
    # selection of the top entries (k is a few hundred symbols)
    fmt = div > 1 ? "%14.1f %6.2f%%  %s\n" : "%14.0f %6.2f%%  %s\n"
    printf "%14s %7s  %s\n", (div > 1 ? "instr/" div : "instructions"), "share", "function"
    for (i = 1; i <= top && i <= k; ++i) {
      best = i
      for (j = i + 1; j <= k; ++j) if (c[names[j]] > c[names[best]]) best = j
      t = names[i]; names[i] = names[best]; names[best] = t
      printf fmt, c[names[i]] / div, 100 * c[names[i]] / total, names[i]
    }
    printf fmt, total / div, 100, "(total)"
  }' | demangle
