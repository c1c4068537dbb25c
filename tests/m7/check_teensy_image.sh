#!/usr/bin/env bash
# Static checks of the Teensy 4.1 image (it cannot run here): what the i.MX
# RT1062 boot ROM reads must be where and what it expects.
#  - FCFB at 0x60000000: tag "FCFB", version, serial NOR on 4 pads, 8 MB, the
#    quad read LUT (0xEB, 24-bit address, 6 dummy cycles);
#  - IVT at 0x60001000: header 0x432000D1, entry = the ELF entry point with the
#    Thumb bit, boot data at 0x60001020, self pointer;
#  - boot data: start 0x60000000 and a length covering every loaded section;
#  - the vector table at VTOR's 1 kB alignment, initial SP = top of DTCM;
#  - the .hex holds only flash addresses (0x6000_0000-0x607C_0000).
#   check_teensy_image.sh IMAGE.elf IMAGE.hex
set -euo pipefail
elf="$1" hex="$2"
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
arm-none-eabi-objcopy -O binary -j .boot "$elf" "$tmp/boot.bin"
arm-none-eabi-objcopy -O binary -j .text "$elf" "$tmp/text.bin"
entry="$(arm-none-eabi-readelf -h "$elf" | awk '/Entry point/ {print $4}')"
text_addr="0x$(arm-none-eabi-objdump -h "$elf" | awk '$2 == ".text" {print $4}')"
# End of the load image: the highest LMA + size of any loaded section.
load_end="$(arm-none-eabi-objdump -h "$elf" | python3 -c '
import sys
lines = sys.stdin.read().splitlines()
m = 0
for i, l in enumerate(lines):
    f = l.split()
    if len(f) >= 6 and f[0].isdigit() and i + 1 < len(lines) and "LOAD" in lines[i + 1]:
        m = max(m, int(f[4], 16) + int(f[2], 16))
print(hex(m))')"
python3 - "$tmp/boot.bin" "$tmp/text.bin" "$entry" "$text_addr" "$load_end" "$hex" <<'PY'
import struct, sys
boot = open(sys.argv[1], "rb").read()
text = open(sys.argv[2], "rb").read()
entry, text_addr, load_end = (int(v, 16) for v in sys.argv[3:6])
w = lambda buf, off: struct.unpack_from("<I", buf, off)[0]
errors = []
def check(cond, what):
    if not cond: errors.append(what)
check(len(boot) == 0x2000, f".boot is {len(boot):#x} bytes, expected 0x2000")
check(w(boot, 0x000) == 0x42464346, "FCFB tag")
check(w(boot, 0x004) == 0x56010000, "FCFB version")
check(boot[0x44] == 1 and boot[0x45] == 4, "deviceType serial NOR, quad pads")
check(w(boot, 0x50) == 8 * 1024 * 1024, "sflashA1Size 8 MB")
check(w(boot, 0x80) == 0x0A1804EB and w(boot, 0x84) == 0x26043206, "read LUT (0xEB quad I/O)")
check(w(boot, 0x1C0) == 256 and w(boot, 0x1C4) == 4096, "page/sector size")
ivt = 0x1000
check(w(boot, ivt) == 0x432000D1, "IVT header")
check(w(boot, ivt + 4) == entry and entry & 1 == 1, f"IVT entry {w(boot, ivt + 4):#x} vs ELF entry {entry:#x}")
check(w(boot, ivt + 16) == 0x60001020, "IVT boot data pointer")
check(w(boot, ivt + 20) == 0x60001000, "IVT self pointer")
check(w(boot, ivt + 12) == 0 and w(boot, ivt + 24) == 0, "no DCD, no CSF")
check(w(boot, 0x1020) == 0x60000000, "boot data start")
check(0x60000000 + w(boot, 0x1024) >= load_end, f"boot data length {w(boot, 0x1024):#x} short of {load_end:#x}")
check(text_addr % 1024 == 0, "vector table 1 kB aligned")
check(w(text, 0) == 0x20080000, f"initial SP {w(text, 0):#x}")
check(w(text, 4) == entry, "reset vector = entry")
base = 0
for line in open(sys.argv[6]):
    n, addr, kind = int(line[1:3], 16), int(line[3:7], 16), int(line[7:9], 16)
    if kind == 4:
        base = int(line[9:13], 16) << 16
    elif kind == 0:
        a = base + addr
        check(0x60000000 <= a and a + n <= 0x607C0000, f"hex record at {a:#x} outside the flash")
for e in errors:
    print("FAIL:", e)
print("PASS" if not errors else f"{len(errors)} check(s) failed")
sys.exit(1 if errors else 0)
PY
